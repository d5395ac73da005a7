#version 460
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// f2D per pixel (src/net/model.rs, Network::forward, variants ours and
// 2D-only): the depthwise MC convolution of the L0 latent codes within the
// gather radius at the pixel's 3D position, + bias, the batch norm as a
// per-channel affine, LeakyReLU, concatenated with the query attributes
// (normal; SSS: the medium), Dense -> HID (LeakyReLU), Linear -> 1, per
// colour channel; times the light scale. SSS: 0 where there is no medium
// (the ground). On the ground beyond the object's reach: the far field
// (src/core/far_field.rs): AO's exact 1, GI's bounce grid.
//
// With instance norm (NetConfig::instance_norm) the batch norm and the
// head's are normalised by this frame's statistics: a STATS pipeline first
// runs the same gather at the statistics queries (every k-th surface
// sample, src/core/net_config.rs stat_query_ids) and writes their rows,
// net_head_stats.comp turns them into the two affine maps, and the pixel
// pipeline (INSTANCE) reads those.
//
// query_position: xyz world position, w = id (0 nothing, 1 object, 2 ground);
// query_normal: xyz unit normal. output: rgb = the effect (AO in r, g, b),
// a = 1; rgba = 0 where id = 0. One thread per pixel (8x8 tiles: the lanes
// of a subgroup are neighbouring pixels and search the same cells), the
// kernel MLP's weights loaded into private arrays once; no shared memory.
#include "points.glsl"
#include "hash_grid.glsl"
#include "occlusion.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(constant_id = 0) const uint B = 8;
layout(constant_id = 1) const uint NB = 1;
layout(constant_id = 2) const uint C = 8;    // latent channels
layout(constant_id = 3) const uint COL = 1;
layout(constant_id = 4) const uint FQ = 3;   // query attributes (3, or 6 with the medium)
layout(constant_id = 5) const uint HID = 8;  // head width
// Offsets of the tensors in wt[] (the binding starts at the first).
layout(constant_id = 6) const uint W1 = 0;
layout(constant_id = 7) const uint B1 = 0;
layout(constant_id = 8) const uint W2 = 0;
layout(constant_id = 9) const uint B2 = 0;
layout(constant_id = 10) const uint W3 = 0;
layout(constant_id = 11) const uint B3 = 0;
layout(constant_id = 12) const uint BIAS = 0;
layout(constant_id = 13) const uint GAMMA = 0;
layout(constant_id = 14) const uint BETA = 0;
layout(constant_id = 15) const uint DW = 0;   // [C + FQ, HID]
layout(constant_id = 16) const uint DB = 0;
layout(constant_id = 17) const uint OW = 0;   // [HID, 1]
layout(constant_id = 18) const uint OB = 0;
// NetConfig::gather_window: the kernel times (1 - |off|²)², so a point's
// term fades to 0 at the radius (f2D continuous in the pixel's position).
layout(constant_id = 19) const bool WINDOW = false;
// NetConfig::output_activation: 0 linear, 1 sigmoid (AO), 2 softplus (GI, SSS).
layout(constant_id = 20) const uint OUTPUT = 0;
// This pipeline writes the statistics queries' rows instead of pixels.
layout(constant_id = 21) const bool STATS = false;
// The pixel pipeline takes both batch norms' affine maps from `affine`.
layout(constant_id = 22) const bool INSTANCE = false;
// core::STAT_QUERIES.
layout(constant_id = 23) const uint STAT_MAX = 2000;
// NetConfig::occlusion_radius (AO): the last query attribute is the
// point-based occlusion of the surface samples (occlusion.glsl), summed over
// set 0 through its grid (its cells at least half the radius).
layout(constant_id = 24) const bool OCCLUSION = false;
// NetConfig::occlusion_horizon (with OCCLUSION): one more attribute after
// it, the horizon of the same samples (occlusion.glsl).
layout(constant_id = 25) const bool HORIZON = false;
// The effect's own query attributes: the normal, SSS the medium too.
const uint FQ_OWN = FQ - (OCCLUSION ? 1u : 0u) - (OCCLUSION && HORIZON ? 1u : 0u);

float net_output(float y) {
    if (OUTPUT == 1u) return 1.0 / (1.0 + exp(-y));
    if (OUTPUT == 2u) return max(y, 0.0) + log(1.0 + exp(-abs(y)));
    return y;
}

const uint N_MLP = NB * B;

layout(set = 0, binding = 0, std430) readonly buffer L0Points { CloudPoint l0_points[]; };
layout(set = 0, binding = 1, std430) readonly buffer L0Starts { uint l0_starts[]; };
layout(set = 0, binding = 2, std430) readonly buffer L0Entries { uint l0_entries[]; };
layout(set = 0, binding = 3, std430) readonly buffer Weights { float wt[]; };
layout(set = 0, binding = 4, std430) readonly buffer Density { float density[]; };
layout(set = 0, binding = 5, std430) readonly buffer Latent { float latent[]; }; // row j * COL + k, C floats
layout(set = 0, binding = 6, std430) readonly buffer LightScale { float light_scale; };
layout(set = 0, binding = 7, rgba32f) uniform readonly image2D query_position;
layout(set = 0, binding = 8, rgba16f) uniform readonly image2D query_normal;
layout(set = 0, binding = 9, rgba32f) uniform writeonly image2D result;
// Instance norm only: the surface samples (set 0), their count, the
// statistics queries' rows (row i * COL + k: C gathered values + bias, the
// FQ query attributes, then 1, or 0 where the sample is in L0 and no
// query) and the affine maps [scale C, shift C, head scale HID, head
// shift HID].
layout(set = 0, binding = 10, std430) readonly buffer Samples { CloudPoint samples[]; };
layout(set = 0, binding = 11, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 12, std430) writeonly buffer StatRows { float stat_rows[]; };
layout(set = 0, binding = 13, std430) readonly buffer Affine { float affine[]; };
// GI: the bounce grid of far_field_bounce.comp (read when far_bounce = 1).
layout(set = 0, binding = 14, std430) readonly buffer FarGrid { vec4 far_grid[]; };
// OCCLUSION only: the grid over the surface samples (set 0).
layout(set = 0, binding = 15, std430) readonly buffer SampleStarts { uint sample_starts[]; };
layout(set = 0, binding = 16, std430) readonly buffer SampleEntries { uint sample_entries[]; };
#define FAR_GRID_DECLARED
#include "far_field.glsl"

layout(push_constant) uniform Constants {
    GridParams grid;        // of L0
    uvec2 extent;
    float radius;           // gather radius
    float area;             // pi r²
    uint density_offset;    // L0's density slot for the gather's sigma
    float far_value;        // the ground-alone effect (far_field.glsl)
    uint far_bounce;        // 1: the far value is GI's bounce grid instead
    uint ground_from;       // OCCLUSION: set 0's first ground sample (the object's come first)
    vec4 medium_a;          // xyz: ln(1 + sigma_a) of the object's medium
    vec4 medium_s;          // xyz: ln(1 + sigma_s), w: ior - 1
    vec4 far_lo;            // xyz: the object's box min, w: reach
    vec4 far_hi;            // xyz: box max, w: blend band (0: no far field)
    vec4 occlusion;         // x, y: set 0's grid cell and 1 / cell; z: the occlusion radius; w: a sample's area
} pc;

#define NET_B B
#define NET_KB NB
#include "net.glsl"

float acc[C * COL];
// The gather met an L0 point at exactly the query's position: the query is
// that L0 point's own sample (training never queries L0 members).
bool at_l0_point;

void add_pair(uint j, vec3 x) {
    if (all(equal(l0_points[j].position.xyz, x))) at_l0_point = true;
    vec3 off = (l0_points[j].position.xyz - x) / pc.radius;
    float w = 1.0 / max(density[pc.density_offset + j] * pc.area, 1e-12);
    if (WINDOW) {
        float t = max(1.0 - dot(off, off), 0.0);
        w *= t * t;
    }
    uint row = j * COL;
    [[unroll]] for (uint b = 0u; b < NB; ++b) {
        float g[B];
        net_kernel_eval(off, b, g);
        [[unroll]] for (uint o = 0u; o < B; ++o) {
            uint c = b * B + o;
            if (c < C) {
                float gw = g[o] * w;
                [[unroll]] for (uint k = 0u; k < COL; ++k)
                    acc[c * COL + k] += latent[(row + k) * C + c] * gw;
            }
        }
    }
}

// acc = the gather at x (no bias).
void gather_at(vec3 x) {
    at_l0_point = false;
    [[unroll]] for (uint a = 0u; a < C * COL; ++a) acc[a] = 0.0;
    [[unroll]] for (uint b = 0u; b < NB; ++b)
        net_load_kernel(b, b, N_MLP, W1, B1, W2, B2, W3, B3);
    if (net_searchable(x, pc.grid))
    NET_GRID_FOR_EACH(pc.grid, l0_starts, l0_entries, l0_points, x, pc.radius, j, d2, {
        add_pair(j, x);
    })
}

// The occlusion attribute at x with normal n: exp(-F), F the windowed disk
// form factor of the surface samples within the radius (occlusion.glsl),
// summed through set 0's grid. A ground query sums the object's samples
// only (the ground's lie in its plane and add nothing; OcclusionField): they
// come first in set 0 (indices below ground_from) and each bucket's entries
// are sorted by index, so its loop stops at the first ground sample.
// x: the occlusion attribute; y: the horizon (HORIZON only).
vec2 sample_occlusion(vec3 x, vec3 n, bool ground) {
    // Set 0's grid: L0's buckets and capacity, its own cells.
    GridParams g = GridParams(pc.occlusion.x, pc.occlusion.y, pc.grid.bucket_mask, pc.grid.capacity);
    float radius = pc.occlusion.z;
    uint end = ground ? pc.ground_from : 0xffffffffu;
    float sum = 0.0;
    float bins[HORIZON_BINS];
    [[unroll]] for (uint c = 0u; c < HORIZON_BINS; ++c) bins[c] = 0.0;
    vec3 t = vec3(0.0), b = vec3(0.0);
    if (HORIZON) tangent_frame(n, t, b);
    if (net_searchable(x, g))
    NET_GRID_FOR_EACH_BELOW(g, sample_starts, sample_entries, samples, x, radius, end, j, d2, {
        vec3 offset = samples[j].position.xyz - x;
        sum += occlusion_term(offset, d2, n, samples[j].normal.xyz, radius, pc.occlusion.w);
        if (HORIZON) horizon_term(offset, d2, n, t, b, radius, bins);
    })
    return vec2(occlusion_attribute(sum), HORIZON ? horizon_attribute(bins) : 1.0);
}

// Query attributes per colour: the normal; SSS: ln(1 + sigma_a_k),
// ln(1 + sigma_s_k), ior - 1 of the medium (a zero medium on the ground,
// as in the dataset: 0, 0, -1); OCCLUSION: the occlusion attribute, then
// with HORIZON the horizon.
// (A global, like acc: arrays sized by specialisation constants cannot be
// passed to functions.)
float q[FQ * COL];

void query_attributes(vec3 x, vec3 n, bool object) {
    vec2 occ = OCCLUSION ? sample_occlusion(x, n, !object) : vec2(0.0);
    [[unroll]] for (uint k = 0u; k < COL; ++k) {
        q[k * FQ + 0u] = n.x;
        q[k * FQ + 1u] = n.y;
        q[k * FQ + 2u] = n.z;
        if (OCCLUSION) q[k * FQ + FQ_OWN] = occ.x;
        if (OCCLUSION && HORIZON) q[k * FQ + FQ_OWN + 1u] = occ.y;
        if (FQ_OWN > 3u) {
            q[k * FQ + 3u] = object ? pc.medium_a[k] : 0.0;
            q[k * FQ + 4u] = object ? pc.medium_s[k] : 0.0;
            q[k * FQ + 5u] = object ? pc.medium_s.w : -1.0;
        }
    }
}

// STATS: one thread per statistics query; every query is gathered (no
// far field, no medium mask: training's batch statistics include them).
void stats_main() {
    uint i = gl_WorkGroupID.x * 64u + gl_LocalInvocationIndex;
    uint n = counts.count[0].x;
    uint stride = max((n + STAT_MAX - 1u) / STAT_MAX, 1u);
    if (i * stride >= n) return;
    CloudPoint s = samples[i * stride];
    gather_at(s.position.xyz);
    query_attributes(s.position.xyz, s.normal.xyz, s.position.w < 0.5);
    [[unroll]] for (uint k = 0u; k < COL; ++k) {
        uint row = (i * COL + k) * (C + FQ + 1u);
        [[unroll]] for (uint c = 0u; c < C; ++c) stat_rows[row + c] = acc[c * COL + k] + wt[BIAS + c];
        [[unroll]] for (uint f = 0u; f < FQ; ++f) stat_rows[row + C + f] = q[k * FQ + f];
        stat_rows[row + C + FQ] = at_l0_point ? 0.0 : 1.0;
    }
}

void main() {
    if (STATS) {
        stats_main();
        return;
    }
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(p), pc.extent))) return;
    vec4 pos = imageLoad(query_position, p);
    if (pos.w < 0.5) {
        imageStore(result, p, vec4(0.0));
        return;
    }
    bool object = pos.w < 1.5;
    // SSS happens in the medium: none on the ground (the reference's 0 by
    // construction; Network::forward's mask), so nothing to gather there.
    if (FQ_OWN > 3u && !object) {
        imageStore(result, p, vec4(0.0, 0.0, 0.0, 1.0));
        return;
    }
    vec3 x = pos.xyz;
    // Beyond the object's reach the ground is lit as if alone (AO: exactly
    // 1; off for GI and SSS): that value, and no gather to run.
    float net_weight = 1.0;
    vec3 far = vec3(pc.far_value);
    if (!object && pc.far_bounce != 0u) {
        // GI: the bounce grid, its reach from the object's surface.
        vec4 g = far_grid_bilinear(x);
        far = g.rgb;
        net_weight = far_weight_at(g.a, pc.far_lo, pc.far_hi);
    } else if (!object) {
        net_weight = far_network_weight(x, pc.far_lo, pc.far_hi);
    }
    if (net_weight <= 0.0) {
        imageStore(result, p, vec4(far, 1.0));
        return;
    }
    vec3 n = imageLoad(query_normal, p).xyz;
    gather_at(x);
    query_attributes(x, n, object);

    float h[HID * COL];
    [[unroll]] for (uint a = 0u; a < HID * COL; ++a) h[a] = 0.0;
    [[unroll]] for (uint c = 0u; c < C; ++c) {
        float bias = wt[BIAS + c];
        float gamma = INSTANCE ? affine[c] : wt[GAMMA + c];
        float beta = INSTANCE ? affine[C + c] : wt[BETA + c];
        [[unroll]] for (uint k = 0u; k < COL; ++k) {
            float gk = net_lrelu((acc[c * COL + k] + bias) * gamma + beta);
            [[unroll]] for (uint o = 0u; o < HID; ++o) h[o * COL + k] += gk * wt[DW + c * HID + o];
        }
    }
    [[unroll]] for (uint i = 0u; i < FQ; ++i)
        [[unroll]] for (uint o = 0u; o < HID; ++o) {
            float wio = wt[DW + (C + i) * HID + o];
            [[unroll]] for (uint k = 0u; k < COL; ++k) h[o * COL + k] += q[k * FQ + i] * wio;
        }
    vec3 rgb = vec3(0.0);
    [[unroll]] for (uint k = 0u; k < COL; ++k) {
        float s = 0.0;
        [[unroll]] for (uint o = 0u; o < HID; ++o) {
            float ho = h[o * COL + k] + wt[DB + o];
            if (INSTANCE) ho = ho * affine[2u * C + o] + affine[2u * C + HID + o];
            s += net_lrelu(ho) * wt[OW + o];
        }
        rgb[k] = net_output(s + wt[OB]) * light_scale;
    }
    if (COL == 1u) rgb = vec3(rgb.x);
    rgb = mix(far, rgb, net_weight);
    imageStore(result, p, vec4(rgb, 1.0));
}
