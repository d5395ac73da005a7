#version 460
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// Per-L0-point 1x1 layers: the 2D-only `lift` (Dense on x0 -> latent) and
// the 3D-only `point_head` (Dense on [latent, x0], Linear -> 1), per colour
// channel (src/net/model.rs). One thread per L0 point, indirect dispatch.
#include "points.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint COL = 1;
layout(constant_id = 1) const uint NA = 0;     // inputs from `a` (the latent), first
layout(constant_id = 2) const uint NX = 3;     // inputs from x0, after them
layout(constant_id = 3) const uint D_OUT = 8;  // Dense width
layout(constant_id = 4) const uint LINEAR = 0; // 1: Linear D_OUT -> 1 after the Dense
layout(constant_id = 5) const uint OUT_STRIDE = 8;
layout(constant_id = 6) const uint DW = 0;     // [NA + NX, D_OUT]
layout(constant_id = 7) const uint DB = 0;
layout(constant_id = 8) const uint LW = 0;     // [D_OUT, 1]
layout(constant_id = 9) const uint LB = 0;
// The 3D-only head's output activation (NetConfig::output_activation: 0
// linear, 1 sigmoid, 2 softplus), as net_gather.comp.
layout(constant_id = 10) const uint OUTPUT = 0;

float net_output(float y) {
    if (OUTPUT == 1u) return 1.0 / (1.0 + exp(-y));
    if (OUTPUT == 2u) return max(y, 0.0) + log(1.0 + exp(-abs(y)));
    return y;
}

layout(set = 0, binding = 0, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) readonly buffer A { float a_in[]; };  // NA floats per row
layout(set = 0, binding = 2, std430) readonly buffer X0 { float x0[]; };   // NX floats per row
layout(set = 0, binding = 3, std430) readonly buffer Weights { float wt[]; };
layout(set = 0, binding = 4, std430) writeonly buffer Out { float out_rows[]; };

layout(push_constant) uniform Constants {
    uint set_index;
    uint pad0;
    uint pad1;
    uint pad2;
} pc;

float net_lrelu(float x) {
    return x >= 0.0 ? x : 0.2 * x;
}

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= counts.count[pc.set_index / 4u][pc.set_index % 4u]) return;
    [[unroll]] for (uint k = 0u; k < COL; ++k) {
        uint row = i * COL + k;
        float d[D_OUT];
        [[unroll]] for (uint o = 0u; o < D_OUT; ++o) d[o] = 0.0;
        [[dont_unroll]] for (uint c = 0u; c < NA; ++c) {
            float x = a_in[row * NA + c];
            [[unroll]] for (uint o = 0u; o < D_OUT; ++o) d[o] += x * wt[DW + c * D_OUT + o];
        }
        [[dont_unroll]] for (uint c = 0u; c < NX; ++c) {
            float x = x0[row * NX + c];
            [[unroll]] for (uint o = 0u; o < D_OUT; ++o) d[o] += x * wt[DW + (NA + c) * D_OUT + o];
        }
        if (LINEAR != 0u) {
            float s = 0.0;
            [[unroll]] for (uint o = 0u; o < D_OUT; ++o)
                s += net_lrelu(d[o] + wt[DB + o]) * wt[LW + o];
            out_rows[row * OUT_STRIDE] = net_output(s + wt[LB]);
        } else {
            [[unroll]] for (uint o = 0u; o < D_OUT; ++o)
                out_rows[row * OUT_STRIDE + o] = net_lrelu(d[o] + wt[DB + o]);
        }
    }
}
