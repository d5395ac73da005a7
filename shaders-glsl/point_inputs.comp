#version 460
#extension GL_GOOGLE_include_directive : require
// The network's per-point inputs x0 (src/net/features.rs point_row), one
// row per (L0 point i, colour channel k) at row i * colours + k:
// AO: normal; GI: normal, E_direct_k / light_scale, albedo_k;
// SSS: GI's + ln(1 + sigma_a_k), ln(1 + sigma_s_k), ior - 1 (the ground has
// no medium: 0, 0, -1, as in the datasets).
#include "frame.glsl"
#include "points.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std140) uniform Frame { FrameUniforms frame; };
layout(set = 0, binding = 1, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 2, std430) readonly buffer Points { CloudPoint points[]; };
layout(set = 0, binding = 3, std430) readonly buffer Direct { vec4 direct[]; };
layout(set = 0, binding = 4, std430) readonly buffer Scale { float light_scale; };
layout(set = 0, binding = 5, std430) writeonly buffer Inputs { float x0[]; };

layout(push_constant) uniform Constants {
    uint effect;   // EFFECT_AO / GI / SSS
    uint colours;  // 1 (AO) or 3
    uint inputs;   // floats per row
    uint pad;
    vec4 sigma_a;  // the object's medium (SSS)
    vec4 sigma_s;  // w: ior
} pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= counts.count[0].y) return;
    CloudPoint p = points[i];
    bool ground = p.position.w > 0.5;
    vec3 albedo = ground ? frame.ground_albedo.rgb : frame.object_albedo.rgb;
    // Scale 0: no light reached L0 (point_scale.comp).
    vec3 e = light_scale > 0.0 ? direct[i].rgb / light_scale : vec3(0.0);
    for (uint k = 0u; k < pc.colours; ++k) {
        uint o = (i * pc.colours + k) * pc.inputs;
        x0[o + 0u] = p.normal.x;
        x0[o + 1u] = p.normal.y;
        x0[o + 2u] = p.normal.z;
        if (pc.effect == EFFECT_AO) continue;
        x0[o + 3u] = e[k];
        x0[o + 4u] = albedo[k];
        if (pc.effect != EFFECT_SSS) continue;
        x0[o + 5u] = ground ? 0.0 : log(1.0 + max(pc.sigma_a[k], 0.0));
        x0[o + 6u] = ground ? 0.0 : log(1.0 + max(pc.sigma_s[k], 0.0));
        x0[o + 7u] = ground ? -1.0 : pc.sigma_s.w - 1.0;
    }
}
