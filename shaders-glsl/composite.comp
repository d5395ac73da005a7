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

const float PI = 3.14159265358979;

// Fraction of the light that reaches `p`: 3x3 hardware-PCF taps.
float shadow_factor(uint layer, vec3 p) {
    vec4 clip = frame.shadow_view_proj[layer] * vec4(p, 1.0);
    if (clip.w <= 0.0) return 1.0;
    vec3 ndc = clip.xyz / clip.w;
    vec2 uv = ndc.xy * 0.5 + 0.5;
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0))) || ndc.z > 1.0) return 1.0;
    vec2 texel = 1.0 / vec2(textureSize(shadow_maps, 0).xy);
    float lit = 0.0;
    for (int y = -1; y <= 1; ++y)
        for (int x = -1; x <= 1; ++x)
            lit += texture(shadow_maps, vec4(uv + vec2(x, y) * texel, float(layer), ndc.z));
    return lit / 9.0;
}

uint cube_face(vec3 d) {
    vec3 a = abs(d);
    if (a.x >= a.y && a.x >= a.z) return d.x >= 0.0 ? 0u : 1u;
    if (a.y >= a.z) return d.y >= 0.0 ? 2u : 3u;
    return d.z >= 0.0 ? 4u : 5u;
}

// Direct irradiance (W/m^2, RGB) at p with normal n, and the mean shadow factor.
vec3 direct_irradiance(vec3 p, vec3 n, out float visibility) {
    vec3 e = vec3(0.0);
    float vis_sum = 0.0;
    vec3 p_offset = p + n * frame.params.y;
    for (uint i = 0u; i < frame.counts.x; ++i) {
        vec4 lp = frame.light_position[i];
        vec3 to_light;
        vec3 intensity = frame.light_intensity[i].rgb;
        float falloff;
        uint layer = frame.light_shadow[i].x;
        if (lp.w > 0.5) {
            vec3 d = lp.xyz - p;
            float dist2 = max(dot(d, d), 1e-12);
            to_light = d * inversesqrt(dist2);
            falloff = 1.0 / dist2;
            layer += cube_face(p_offset - lp.xyz);
        } else {
            to_light = lp.xyz;
            falloff = 1.0;
        }
        float cos_theta = max(dot(n, to_light), 0.0);
        float v = cos_theta > 0.0 ? shadow_factor(layer, p_offset) : 0.0;
        vis_sum += v;
        e += intensity * (cos_theta * falloff * v);
    }
    visibility = frame.counts.x > 0u ? vis_sum / float(frame.counts.x) : 1.0;
    return e;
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
    vec3 hdr;
    vec3 ldr;
    uint mode = frame.counts.y;
    if (mode == VIEW_ALBEDO) {
        hdr = albedo; ldr = srgb_encode(albedo);
    } else if (mode == VIEW_NORMAL) {
        hdr = n; ldr = n * 0.5 + 0.5;
    } else if (mode == VIEW_DIRECT_IRRADIANCE) {
        hdr = e_direct; ldr = tonemap(e_direct, frame.params.x / PI);
    } else if (mode == VIEW_SHADOW) {
        hdr = vec3(visibility); ldr = vec3(visibility);
    } else {
        hdr = radiance; ldr = tonemap(radiance, frame.params.x);
    }
    imageStore(out_hdr, pixel, vec4(hdr, 1.0));
    imageStore(out_ldr, pixel, vec4(ldr, 1.0));
}
