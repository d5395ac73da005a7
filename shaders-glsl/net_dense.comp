#version 460
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// A 1x1 Dense layer of f3D (src/net/layers.rs, batch norm folded into W, b):
//   out = lrelu(W^T x + b),  x = columns IN_COL..IN_COL + D_IN of the row
// (RAW: out = W^T x + b, which net_instance_norm.comp then normalises)
// (a concatenation [a, b] is two adjacent column ranges), W [D_IN, D_OUT].
// One thread per point of the level (indirect dispatch), all colour
// channels; the outputs in chunks of 8 (8 * COL accumulators in registers).
#include "points.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint COL = 1;
layout(constant_id = 1) const uint D_IN = 8;
layout(constant_id = 2) const uint D_OUT = 8;
layout(constant_id = 3) const uint IN_STRIDE = 8;
layout(constant_id = 4) const uint IN_COL = 0;
layout(constant_id = 5) const uint OUT_STRIDE = 8;
layout(constant_id = 6) const uint OUT_COL = 0;
layout(constant_id = 7) const uint DW = 0;
layout(constant_id = 8) const uint DB = 0;
layout(constant_id = 9) const bool RAW = false;

layout(set = 0, binding = 0, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) readonly buffer Weights { float wt[]; };
layout(set = 0, binding = 2, std430) readonly buffer In { float in_feat[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Out { float out_feat[]; };

layout(push_constant) uniform Constants {
    uint set_index;
    uint pad0;
    uint pad1;
    uint pad2;
} pc;

const uint CHUNK = 8u;

float net_lrelu(float x) {
    return x >= 0.0 ? x : 0.2 * x;
}

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= counts.count[pc.set_index / 4u][pc.set_index % 4u]) return;
    uint row = i * COL;
    [[dont_unroll]] for (uint d0 = 0u; d0 < D_OUT; d0 += CHUNK) {
        float d[CHUNK * COL];
        [[unroll]] for (uint a = 0u; a < CHUNK * COL; ++a) d[a] = 0.0;
        [[dont_unroll]] for (uint c = 0u; c < D_IN; ++c) {
            float x[COL];
            [[unroll]] for (uint k = 0u; k < COL; ++k)
                x[k] = in_feat[(row + k) * IN_STRIDE + IN_COL + c];
            [[unroll]] for (uint o = 0u; o < CHUNK; ++o) {
                float w = d0 + o < D_OUT ? wt[DW + c * D_OUT + d0 + o] : 0.0;
                [[unroll]] for (uint k = 0u; k < COL; ++k) d[o * COL + k] += x[k] * w;
            }
        }
        [[unroll]] for (uint o = 0u; o < CHUNK; ++o) {
            if (d0 + o < D_OUT) {
                float b = wt[DB + d0 + o];
                [[unroll]] for (uint k = 0u; k < COL; ++k)
                    out_feat[(row + k) * OUT_STRIDE + OUT_COL + d0 + o] =
                        RAW ? d[o * COL + k] + b : net_lrelu(d[o * COL + k] + b);
            }
        }
    }
}
