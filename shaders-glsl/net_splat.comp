#version 460
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// f2D of the 3D-only ablation (src/net/model.rs, splat_pairs): the per-L0-point
// predictions splatted to each pixel with the normal-aware weights
//   w_j = max(0, n_q . n_j)² (1 - |y_j - x| / r)²   (|y_j - x| < r),
// averaged with EMPTY_VALUE (Effect::empty_splat_value: AO 1, else 0) at
// weight FALLBACK_WEIGHT (SPLAT_FALLBACK_WEIGHT: continuous where the last
// point leaves the radius), the points' values times the light scale;
// SSS is 0 on the ground (no medium there), which is not searched; on the
// ground beyond the object's reach, the far field (src/core/far_field.rs):
// AO's exact 1, GI's bounce grid.
// Images as in net_gather.comp. One thread per pixel.
#include "points.glsl"
#include "hash_grid.glsl"
#include "net.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(constant_id = 0) const uint COL = 1;
layout(constant_id = 1) const float EMPTY_VALUE = 0.0;
// SSS: 0 on the ground, which has no medium (Network::forward's mask).
layout(constant_id = 2) const bool ZERO_WITHOUT_MEDIUM = false;
layout(constant_id = 3) const float FALLBACK_WEIGHT = 1e-3;

layout(set = 0, binding = 0, std430) readonly buffer L0Points { CloudPoint l0_points[]; };
layout(set = 0, binding = 1, std430) readonly buffer L0Starts { uint l0_starts[]; };
layout(set = 0, binding = 2, std430) readonly buffer L0Entries { uint l0_entries[]; };
layout(set = 0, binding = 3, std430) readonly buffer Values { float values[]; }; // row j * COL + k
layout(set = 0, binding = 4, std430) readonly buffer LightScale { float light_scale; };
layout(set = 0, binding = 5, rgba32f) uniform readonly image2D query_position;
layout(set = 0, binding = 6, rgba16f) uniform readonly image2D query_normal;
layout(set = 0, binding = 7, rgba32f) uniform writeonly image2D result;
// GI: the bounce grid of far_field_bounce.comp (read when far_bounce = 1).
layout(set = 0, binding = 8, std430) readonly buffer FarGrid { vec4 far_grid[]; };
#define FAR_GRID_DECLARED
#include "far_field.glsl"

layout(push_constant) uniform Constants {
    GridParams grid;    // of L0
    uvec2 extent;
    float radius;       // splat radius (the gather radius)
    uint far_bounce;    // 1: the far value is GI's bounce grid, else EMPTY_VALUE
    vec4 far_lo;        // the far field (far_field.glsl)
    vec4 far_hi;
} pc;

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(uvec2(p), pc.extent))) return;
    vec4 pos = imageLoad(query_position, p);
    if (pos.w < 0.5) {
        imageStore(result, p, vec4(0.0));
        return;
    }
    if (ZERO_WITHOUT_MEDIUM && pos.w > 1.5) {
        imageStore(result, p, vec4(0.0, 0.0, 0.0, 1.0));
        return;
    }
    vec3 x = pos.xyz;
    bool ground = pos.w > 1.5;
    float net_weight = 1.0;
    vec3 far = vec3(EMPTY_VALUE);
    if (ground && pc.far_bounce != 0u) {
        // GI: the bounce grid, its reach from the object's surface.
        vec4 g = far_grid_bilinear(x);
        far = g.rgb;
        net_weight = far_weight_at(g.a, pc.far_lo, pc.far_hi);
    } else if (ground) {
        net_weight = far_network_weight(x, pc.far_lo, pc.far_hi);
    }
    if (net_weight <= 0.0) {
        imageStore(result, p, vec4(far, 1.0));
        return;
    }
    vec3 n = imageLoad(query_normal, p).xyz;
    float total = 0.0;
    vec3 sum = vec3(0.0);
    if (net_searchable(x, pc.grid))
    NET_GRID_FOR_EACH(pc.grid, l0_starts, l0_entries, l0_points, x, pc.radius, j, d2, {
        float facing = max(dot(n, l0_points[j].normal.xyz), 0.0);
        float fall = 1.0 - sqrt(d2) / pc.radius;
        float w = facing * facing * (fall * fall);
        if (w > 0.0) {
            total += w;
            [[unroll]] for (uint k = 0u; k < COL; ++k) sum[k] += w * values[j * COL + k];
        }
    })
    vec3 rgb = (sum * light_scale + FALLBACK_WEIGHT * EMPTY_VALUE) / (total + FALLBACK_WEIGHT);
    if (COL == 1u) rgb = vec3(rgb.x);
    rgb = mix(far, rgb, net_weight);
    imageStore(result, p, vec4(rgb, 1.0));
}
