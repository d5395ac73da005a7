#version 460
#extension GL_GOOGLE_include_directive : require
// GI's far field (src/core/far_field.rs, the CPU oracle: bounce_emitters,
// bounce_grid): the object's light bounced onto the ground, from the L0
// points and their direct light. Beyond the object's reach the ground's
// E_indirect is the object's radiosity seen from there, and the object's
// own indirect light is, to first order, the ground's direct light bounced
// up: two Lambertian point-emitter sums, no visibility (the shadow maps are
// in E_direct already). Three stages (specialisation constant STAGE):
//   0 COUNT: one workgroup counts the object's and the ground's L0 points
//     (each point then stands for area / count) and writes the grid header;
//   1 EMIT: per L0 point, the object's emitted power (W/sr, RGB): albedo/pi
//     (E_direct + E from the ground's emitters) * area; 0 on the ground;
//   2 GRID: per texel of an N x N grid over the ground square, the
//     irradiance from the object's emitters (rgb) and the distance to the
//     nearest object point (a: GI's reach is measured from the surface).
//     The pixel passes sample it bilinearly (far_field.glsl).
// Fixed summation orders (L0 order; a fixed reduction tree): deterministic.
// The renderer's L0 is in sample-id order, object samples first, so the
// parts are contiguous and the loops run over one part only; otherwise
// (COUNT checks) they run over all points and skip the other part, with the
// same terms in the same order.
#include "frame.glsl"
#include "points.glsl"
#include "far_field.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint STAGE = 0;

layout(set = 0, binding = 0, std140) uniform Frame { FrameUniforms frame; };
layout(set = 0, binding = 1, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 2, std430) readonly buffer Points { CloudPoint points[]; };
layout(set = 0, binding = 3, std430) readonly buffer Direct { vec4 direct[]; };
// [0]: object and ground L0 counts, and 1 if the object's points lead L0
// (the parts contiguous); [1..]: per L0 point, rgb power, a = 1 on the object.
layout(set = 0, binding = 4, std430) buffer Emitters { vec4 emit[]; };
layout(set = 0, binding = 5, std430) buffer Grid { vec4 far_grid[]; };

layout(push_constant) uniform Constants {
    float half_size;    // the grid spans [-half, half]^2 of the ground plane
    uint texels;        // per side
    float object_area;  // the object's surface
    float patch_area;   // the sampled ground patch
} pc;

const float INV_PI = 0.31830988618;

shared uint object_part[64];
shared uint ground_part[64];
// The last object point's index + 1 and the first ground point's index.
shared uint object_end[64];
shared uint ground_start[64];

void count_main() {
    uint t = gl_LocalInvocationID.x;
    uint n = counts.count[0].y;
    uint o = 0u, g = 0u, oe = 0u, gs = n;
    for (uint i = t; i < n; i += 64u) {
        if (points[i].position.w < 0.5) {
            ++o;
            oe = i + 1u;
        } else {
            ++g;
            gs = min(gs, i);
        }
    }
    object_part[t] = o;
    ground_part[t] = g;
    object_end[t] = oe;
    ground_start[t] = gs;
    barrier();
    for (uint s = 32u; s > 0u; s >>= 1u) {
        if (t < s) {
            object_part[t] += object_part[t + s];
            ground_part[t] += ground_part[t + s];
            object_end[t] = max(object_end[t], object_end[t + s]);
            ground_start[t] = min(ground_start[t], ground_start[t + s]);
        }
        barrier();
    }
    if (t == 0u) {
        float contiguous = object_end[0] <= ground_start[0] ? 1.0 : 0.0;
        emit[0] = vec4(float(object_part[0]), float(ground_part[0]), contiguous, 0.0);
        far_grid[0] = vec4(pc.half_size, float(pc.texels), 0.0, 0.0);
    }
}

// Irradiance at (x, n) from an emitter at (p, m) of power `power`, its
// distance squared kept above `min_d2` (the area it stands for: a point
// emitter nearer than its own size is not one).
vec3 emitter_term(vec3 x, vec3 n, vec3 p, vec3 m, vec3 power, float min_d2) {
    vec3 v = x - p;
    float d2 = max(dot(v, v), min_d2);
    vec3 w = v * inversesqrt(max(dot(v, v), 1e-30));
    float c = max(dot(m, w), 0.0) * max(-dot(n, w), 0.0);
    return power * (c / d2);
}

void emit_main() {
    uint i = gl_GlobalInvocationID.x;
    uint n = counts.count[0].y;
    if (i >= n) return;
    CloudPoint p = points[i];
    if (p.position.w > 0.5) {
        emit[1u + i] = vec4(0.0);
        return;
    }
    vec4 parts = emit[0];
    float ground_a = pc.patch_area / max(parts.y, 1.0);
    float object_a = pc.object_area / max(parts.x, 1.0);
    vec3 up = vec3(0.0);
    for (uint j = parts.z > 0.5 ? uint(parts.x) : 0u; j < n; ++j) {
        CloudPoint g = points[j];
        if (g.position.w < 0.5) continue;
        vec3 power = frame.ground_albedo.rgb * INV_PI * direct[j].rgb * ground_a;
        up += emitter_term(p.position.xyz, p.normal.xyz, g.position.xyz, g.normal.xyz, power, ground_a);
    }
    vec3 power = frame.object_albedo.rgb * INV_PI * (direct[i].rgb + up) * object_a;
    emit[1u + i] = vec4(power, 1.0);
}

void grid_main() {
    uint t = gl_GlobalInvocationID.x;
    uint side = pc.texels;
    if (t >= side * side) return;
    vec3 x = far_grid_texel_centre(t, side, pc.half_size);
    vec4 parts = emit[0];
    uint n = parts.z > 0.5 ? uint(parts.x) : counts.count[0].y;
    float object_a = pc.object_area / max(parts.x, 1.0);
    vec3 e = vec3(0.0);
    float nearest2 = 1e30;
    for (uint j = 0u; j < n; ++j) {
        vec4 power = emit[1u + j];
        if (power.a < 0.5) continue;
        CloudPoint p = points[j];
        e += emitter_term(x, vec3(0.0, 1.0, 0.0), p.position.xyz, p.normal.xyz, power.rgb, object_a);
        vec3 v = x - p.position.xyz;
        nearest2 = min(nearest2, dot(v, v));
    }
    far_grid[1u + t] = vec4(e, sqrt(nearest2));
}

void main() {
    if (STAGE == 0u) count_main();
    else if (STAGE == 1u) emit_main();
    else grid_main();
}
