#version 460
#extension GL_GOOGLE_include_directive : require
// f2D's instance norm (NetConfig::instance_norm; src/net/model.rs, the
// batch norms with own statistics over the statistics queries): from the
// rows net_gather.comp's STATS pipeline wrote (C gathered values + bias,
// FQ query attributes, 1 for a query or 0 for an L0 member, per statistics
// query and colour: the sums take the queries only), the batch norm's
// affine map (scale, shift per latent channel), then the head Dense's
// (f2d.d: W^T [lrelu(g * scale + shift), q] + b, normalised by its own
// mean and variance over the same rows). One workgroup: the reductions
// need every row.
#include "points.glsl"
#define WORKGROUP_SUM_SIZE 256u
#include "workgroup_sum.glsl"

layout(local_size_x = WORKGROUP_SUM_SIZE) in;

layout(constant_id = 0) const uint C = 8;
layout(constant_id = 1) const uint COL = 1;
layout(constant_id = 2) const uint FQ = 3;
layout(constant_id = 3) const uint HID = 8;
layout(constant_id = 4) const uint GAMMA = 0;   // f2d.bn.gamma
layout(constant_id = 5) const uint BETA = 0;    // f2d.bn.beta
layout(constant_id = 6) const uint DW = 0;      // f2d.d.w [C + FQ, HID]
layout(constant_id = 7) const uint DB = 0;      // f2d.d.b
layout(constant_id = 8) const uint DGAMMA = 0;  // f2d.d.bn.gamma
layout(constant_id = 9) const uint DBETA = 0;   // f2d.d.bn.beta
layout(constant_id = 10) const uint STAT_MAX = 2000;

layout(set = 0, binding = 0, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) readonly buffer Weights { float wt[]; };
layout(set = 0, binding = 2, std430) readonly buffer StatRows { float stat_rows[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Affine { float affine[]; };

const uint GROUP = WORKGROUP_SUM_SIZE;
const uint W = C + FQ + 1u;
// src/net/layers.rs BN_EPS.
const float EPS = 1e-5;

shared float scale1[C];
shared float shift1[C];

float net_lrelu(float x) {
    return x >= 0.0 ? x : 0.2 * x;
}

// The head's raw output o at row r (its 1x1 before the batch norm).
float head_raw(uint r, uint o) {
    float h = wt[DB + o];
    for (uint c = 0u; c < C; ++c)
        h += net_lrelu(stat_rows[r * W + c] * scale1[c] + shift1[c]) * wt[DW + c * HID + o];
    for (uint f = 0u; f < FQ; ++f) h += stat_rows[r * W + C + f] * wt[DW + (C + f) * HID + o];
    return h;
}

// Row r counts (1) or is an L0 member (0).
float valid(uint r) {
    return stat_rows[r * W + C + FQ];
}

void main() {
    uint t = gl_LocalInvocationID.x;
    uint n = counts.count[0].x;
    uint stride = max((n + STAT_MAX - 1u) / STAT_MAX, 1u);
    uint rows = (n + stride - 1u) / stride * COL;
    float count = 0.0;
    for (uint r = t; r < rows; r += GROUP) count += valid(r);
    count = workgroup_sum(count);
    if (count == 0.0) {
        // No statistics: identity maps (the pixel pass then has no queries either).
        for (uint i = t; i < 2u * (C + HID); i += GROUP)
            affine[i] = (i < C || (i >= 2u * C && i < 2u * C + HID)) ? 1.0 : 0.0;
        return;
    }
    // Sums of offsets from the first row, as BatchNorm::forward_rows.
    for (uint c = 0u; c < C; ++c) {
        float first = stat_rows[c];
        float s = 0.0;
        for (uint r = t; r < rows; r += GROUP) s += valid(r) * (stat_rows[r * W + c] - first);
        float mean_offset = workgroup_sum(s) / count;
        float q = 0.0;
        for (uint r = t; r < rows; r += GROUP) {
            float d = (stat_rows[r * W + c] - first) - mean_offset;
            q += valid(r) * d * d;
        }
        float var = workgroup_sum(q) / count;
        float mean = first + mean_offset;
        float sc = wt[GAMMA + c] * inversesqrt(var + EPS);
        if (t == 0u) {
            scale1[c] = sc;
            shift1[c] = wt[BETA + c] - mean * sc;
            affine[c] = sc;
            affine[C + c] = wt[BETA + c] - mean * sc;
        }
    }
    barrier();
    for (uint o = 0u; o < HID; ++o) {
        float first = head_raw(0u, o);
        float s = 0.0;
        for (uint r = t; r < rows; r += GROUP) s += valid(r) * (head_raw(r, o) - first);
        float mean_offset = workgroup_sum(s) / count;
        float q = 0.0;
        for (uint r = t; r < rows; r += GROUP) {
            float d = (head_raw(r, o) - first) - mean_offset;
            q += valid(r) * d * d;
        }
        float var = workgroup_sum(q) / count;
        float mean = first + mean_offset;
        float sc = wt[DGAMMA + o] * inversesqrt(var + EPS);
        if (t == 0u) {
            affine[2u * C + o] = sc;
            affine[2u * C + HID + o] = wt[DBETA + o] - mean * sc;
        }
    }
}
