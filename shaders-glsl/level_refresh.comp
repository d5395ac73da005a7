#version 460
#extension GL_GOOGLE_include_directive : require
// The stable selection's per-frame step (src/render/point_hierarchy.rs,
// cmd_refresh): the points of level set s + 1 keep the sample ids chosen
// once on the rest pose and take this frame's position and normal of those
// samples from set 0 (bound as the input set, whose ids are the indices).
#include "hierarchy_pass.glsl"

layout(local_size_x = 64) in;

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= set_count(pc.set_index + 1u)) return;
    out_points[k] = in_points[out_ids[k]];
}
