#version 460
#extension GL_GOOGLE_include_directive : require
// The light scale of the GI / SSS inputs (src/net/features.rs light_scale):
// the mean direct luminance over the L0 points, or 0 when it is not positive
// (no light reaches the points). The outputs are multiplied by it, and light
// transport is linear in the light, so no direct light means no GI / SSS —
// the network's response to all-zero inputs is its biases, not 0
// (docs/robustness.md). point_inputs.comp then writes 0 for the light
// columns, as the CPU's E / light_divisor(0) = E / 1 = 0.
// One workgroup; a fixed summation order, so the result is deterministic.
#include "points.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) readonly buffer Direct { vec4 direct[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Scale { float light_scale; };

shared float partial[64];

void main() {
    uint t = gl_LocalInvocationID.x;
    uint n = counts.count[0].y;
    float sum = 0.0;
    for (uint i = t; i < n; i += 64u) {
        vec3 e = direct[i].rgb;
        sum += 0.2126 * e.r + 0.7152 * e.g + 0.0722 * e.b;
    }
    partial[t] = sum;
    barrier();
    for (uint s = 32u; s > 0u; s >>= 1u) {
        if (t < s) partial[t] += partial[t + s];
        barrier();
    }
    if (t == 0u) {
        float mean = partial[0] / float(max(n, 1u));
        bool usable = !isnan(mean) && !isinf(mean) && mean > 1e-12;
        light_scale = usable ? mean : 0.0;
    }
}
