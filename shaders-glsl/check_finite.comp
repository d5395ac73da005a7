#version 460
#extension GL_GOOGLE_include_directive : require
// Debug reduction (DEEPLIGHT_CHECK_FINITE): counts the NaN/Inf floats of one
// buffer into its slot of the result. Tests the exponent bits rather than
// isnan/isinf, which fast-math compilers may fold away.
#include "points.glsl"

layout(local_size_x = 256) in;

layout(set = 0, binding = 0, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) readonly buffer Data { uint words[]; };
layout(set = 0, binding = 2, std430) buffer Result { uint non_finite[]; };

layout(push_constant) uniform Constants {
    // Items to check: the count of point set `set_index`, or `items` when
    // set_index is 0xffffffff.
    uint set_index;
    uint items;
    uint words_per_item;
    uint slot;
};

void main() {
    uint n = set_index == 0xffffffffu ? items : counts.count[set_index / 4u][set_index % 4u];
    uint total = n * words_per_item;
    uint stride = gl_NumWorkGroups.x * 256u;
    uint bad = 0u;
    for (uint i = gl_GlobalInvocationID.x; i < total; i += stride) {
        if ((words[i] & 0x7f800000u) == 0x7f800000u) bad++;
    }
    if (bad > 0u) atomicAdd(non_finite[slot], bad);
}
