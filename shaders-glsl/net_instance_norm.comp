#version 460
#extension GL_GOOGLE_include_directive : require
// Instance norm + LeakyReLU of one f3D Dense layer (NetConfig::instance_norm;
// src/net/layers.rs, BatchNorm with own_stats): the columns COL0..COL0 + D
// of every row of one level (points x colour channels) are normalised by
// their own mean and variance over those rows, then scaled by gamma and
// shifted by beta, in place. One workgroup: a level has at most a few
// thousand rows, and the two reductions need them all.
#include "points.glsl"
#define WORKGROUP_SUM_SIZE 256u
#include "workgroup_sum.glsl"

layout(local_size_x = WORKGROUP_SUM_SIZE) in;

layout(constant_id = 0) const uint COL = 1;
layout(constant_id = 1) const uint D = 8;
layout(constant_id = 2) const uint STRIDE = 8;
layout(constant_id = 3) const uint COL0 = 0;
layout(constant_id = 4) const uint GAMMA = 0;
layout(constant_id = 5) const uint BETA = 0;

layout(set = 0, binding = 0, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) readonly buffer Weights { float wt[]; };
layout(set = 0, binding = 2, std430) buffer Features { float feat[]; };

layout(push_constant) uniform Constants {
    uint set_index;
    uint pad0;
    uint pad1;
    uint pad2;
} pc;

const uint GROUP = WORKGROUP_SUM_SIZE;
// src/net/layers.rs BN_EPS.
const float EPS = 1e-5;

float net_lrelu(float x) {
    return x >= 0.0 ? x : 0.2 * x;
}

void main() {
    uint rows = counts.count[pc.set_index / 4u][pc.set_index % 4u] * COL;
    if (rows == 0u) return;
    uint t = gl_LocalInvocationID.x;
    for (uint c = 0u; c < D; ++c) {
        uint col = COL0 + c;
        // Offsets from the first row (BatchNorm::forward_rows sums the same):
        // a constant column has exactly zero deviations and gives beta.
        float first = feat[col];
        float s = 0.0;
        for (uint r = t; r < rows; r += GROUP) s += feat[r * STRIDE + col] - first;
        float mean_offset = workgroup_sum(s) / float(rows);
        // Two passes: the variance of the centred values (no cancellation).
        float q = 0.0;
        for (uint r = t; r < rows; r += GROUP) {
            float d = (feat[r * STRIDE + col] - first) - mean_offset;
            q += d * d;
        }
        float var = workgroup_sum(q) / float(rows);
        float mean = first + mean_offset;
        float scale = wt[GAMMA + c] * inversesqrt(var + EPS);
        // Every thread has read `first` before the first sum's barrier.
        for (uint r = t; r < rows; r += GROUP) {
            uint at = r * STRIDE + col;
            feat[at] = net_lrelu((feat[at] - mean) * scale + wt[BETA + c]);
        }
    }
}
