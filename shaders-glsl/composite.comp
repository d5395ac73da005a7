#version 460
#extension GL_GOOGLE_include_directive : require
// Direct diffuse lighting with shadow maps, written as linear radiance (HDR)
// and tone-mapped display colour (LDR).
#include "frame.glsl"
#include "tonemap.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(set = 0, binding = 0, std140) uniform Frame { FrameUniforms frame; };
layout(set = 0, binding = 1, rgba32f) uniform readonly image2D g_position;
layout(set = 0, binding = 2, rgba16f) uniform readonly image2D g_normal;
layout(set = 0, binding = 3, rgba8) uniform readonly image2D g_albedo;
layout(set = 0, binding = 4) uniform sampler2DArrayShadow shadow_maps;
layout(set = 0, binding = 5, rgba32f) uniform writeonly image2D out_hdr;
layout(set = 0, binding = 6, rgba8) uniform writeonly image2D out_ldr;
// The learned effect (rgb in its reference units; a = 1 where a surface is seen).
layout(set = 0, binding = 7, rgba32f) uniform readonly image2D effect_buffer;
// A second method's effect for a split comparison (columns from shading.z on).
layout(set = 0, binding = 8, rgba32f) uniform readonly image2D compare_buffer;

#include "lighting.glsl"

// A perceptual blue-to-yellow ramp for values in [0, 1] (AO in false colour).
vec3 false_colour(float t) {
    t = clamp(t, 0.0, 1.0);
    vec3 c0 = vec3(0.267, 0.005, 0.329), c1 = vec3(0.128, 0.567, 0.551), c2 = vec3(0.993, 0.906, 0.144);
    return t < 0.5 ? mix(c0, c1, t * 2.0) : mix(c1, c2, t * 2.0 - 1.0);
}

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (pixel.x >= int(frame.counts.z) || pixel.y >= int(frame.counts.w)) return;
    vec4 pos = imageLoad(g_position, pixel);
    uint id = uint(pos.w + 0.5);
    if (id == ID_NONE) {
        // Nothing visible: 0 in the HDR output; a quiet gradient on screen.
        float t = 1.0 - float(pixel.y) / float(frame.counts.w);
        imageStore(out_hdr, pixel, vec4(0.0));
        imageStore(out_ldr, pixel, vec4(mix(vec3(0.09, 0.10, 0.12), vec3(0.24, 0.28, 0.34), t), 1.0));
        return;
    }
    vec3 n = normalize(imageLoad(g_normal, pixel).xyz);
    vec3 albedo = imageLoad(g_albedo, pixel).rgb;
    float visibility;
    vec3 e_direct = direct_irradiance(pos.xyz, n, visibility);
    vec3 radiance = albedo / PI * e_direct;
    bool compared = uint(pixel.x) >= frame.shading.z;
    uint effect = compared ? frame.shading.y : frame.shading.x;
    vec3 fx = effect == EFFECT_OFF ? vec3(0.0)
        : compared ? imageLoad(compare_buffer, pixel).rgb : imageLoad(effect_buffer, pixel).rgb;
    if (effect == EFFECT_AO) {
        radiance = albedo / PI * (e_direct + frame.ambient.rgb * fx.r);
    } else if (effect == EFFECT_GI) {
        radiance = albedo / PI * (e_direct + fx);
    } else if (effect == EFFECT_SSS && id == ID_OBJECT) {
        // The object's medium: what leaves it is the SSS radiance (no
        // specular part; docs/ground-truth.md).
        radiance = fx;
    }
    vec3 hdr;
    vec3 ldr;
    uint mode = frame.counts.y;
    if (mode == VIEW_ALBEDO) {
        hdr = albedo; ldr = srgb_encode(albedo);
    } else if (mode == VIEW_NORMAL) {
        hdr = n; ldr = n * 0.5 + 0.5;
    } else if (mode == VIEW_DIRECT_IRRADIANCE) {
        hdr = e_direct; ldr = tonemap(e_direct, frame.params.x / PI);
    } else if (mode == VIEW_EFFECT) {
        hdr = fx;
        if (effect == EFFECT_AO) ldr = false_colour(fx.r);
        else if (effect == EFFECT_GI) ldr = tonemap(fx, frame.params.x / PI);
        else ldr = tonemap(fx, frame.params.x);
    } else if (mode == VIEW_ERROR) {
        // Already false colour (computed on the CPU against the reference).
        hdr = imageLoad(compare_buffer, pixel).rgb; ldr = hdr;
    } else if (mode == VIEW_SHADOW) {
        hdr = vec3(visibility); ldr = vec3(visibility);
    } else {
        hdr = radiance; ldr = tonemap(radiance, frame.params.x);
    }
    imageStore(out_hdr, pixel, vec4(hdr, 1.0));
    imageStore(out_ldr, pixel, vec4(ldr, 1.0));
}
