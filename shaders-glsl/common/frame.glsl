// Per-frame uniforms, shared by every pass. Mirrors `FrameUniforms` in
// src/render/uniforms.rs (std140; only 16-byte members, so std140 == repr(C)).
// tests/gpu_layouts.rs checks that the two agree.
#ifndef DEEPLIGHT_FRAME_GLSL
#define DEEPLIGHT_FRAME_GLSL

#define MAX_LIGHTS 8
#define MAX_SHADOW_LAYERS 8

#define ID_NONE 0u
#define ID_OBJECT 1u
#define ID_GROUND 2u

#define VIEW_LIT 0u
#define VIEW_ALBEDO 1u
#define VIEW_NORMAL 2u
#define VIEW_DIRECT_IRRADIANCE 3u
#define VIEW_SHADOW 4u
#define VIEW_EFFECT 5u
// The compare buffer shown as display colour (the viewer's FLIP error map).
#define VIEW_ERROR 6u

#define EFFECT_OFF 0u
#define EFFECT_AO 1u
#define EFFECT_GI 2u
#define EFFECT_SSS 3u

struct FrameUniforms {
    mat4 view_proj;
    mat4 inv_view_proj;
    vec4 camera_position;                     // xyz: world position
    vec4 light_position[MAX_LIGHTS];          // w = 1: point light at xyz; w = 0: directional, xyz = unit direction towards the light
    vec4 light_intensity[MAX_LIGHTS];         // rgb: point: radiant intensity (W/sr); directional: irradiance on a surface facing it (W/m^2)
    uvec4 light_shadow[MAX_LIGHTS];           // x: first shadow layer, y: layer count (6: point-light faces +X,-X,+Y,-Y,+Z,-Z; 1: directional)
    mat4 shadow_view_proj[MAX_SHADOW_LAYERS]; // world -> shadow clip space, per layer
    vec4 object_albedo;                       // rgb: linear diffuse albedo
    vec4 ground_albedo;
    uvec4 counts;                             // x: lights, y: view mode, z: width, w: height
    vec4 params;                              // x: exposure, y: shadow normal offset (world units), z: time (s), w: unused
    uvec4 shading;                            // x: effect in the effect buffer (EFFECT_*); y: effect in the comparison buffer; z: first pixel column of the comparison (0xffffffff: none); w: 0
    vec4 ambient;                             // rgb: ambient irradiance (W/m^2) that AO scales; w: 0
};

#endif
