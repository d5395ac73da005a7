#version 460
#extension GL_GOOGLE_include_directive : require
// The occlusion attribute of every surface sample (set 0), as
// OcclusionField::sample_attributes (src/points/occlusion.rs): exp(-F), F the
// windowed disk form factor of the other samples within the radius, seen
// from the sample. net_gather.comp interpolates these at each pixel. One
// thread per sample, taken in the order of set 0's grid entries (lanes with
// points of one cell search the same cells); the grid's cells are at least
// half the radius (point_levels.rs grid_cell_sizes).
#include "points.glsl"
#include "hash_grid.glsl"
#include "net.glsl"
#include "occlusion.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std430) readonly buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) readonly buffer Points { CloudPoint points[]; };
layout(set = 0, binding = 2, std430) readonly buffer GridStarts { uint grid_starts[]; };
layout(set = 0, binding = 3, std430) readonly buffer GridEntries { uint grid_entries[]; };
layout(set = 0, binding = 4, std430) writeonly buffer Occlusion { float occlusion[]; };

layout(push_constant) uniform Constants {
    GridParams grid;    // of set 0
    float radius;       // the occlusion radius (NetConfig::occlusion_radius)
    float area;         // the area a sample stands for
    uint pad0;
    uint pad1;
} pc;

void main() {
    uint t = gl_GlobalInvocationID.x;
    uint n = counts.count[0].x;
    if (t >= n) return;
    uint i = grid_entries[t];
    if (i >= n) return;
    vec3 x = points[i].position.xyz;
    vec3 nx = points[i].normal.xyz;
    float sum = 0.0;
    // The sample itself (d = 0) adds nothing (occlusion_term).
    if (net_searchable(x, pc.grid))
    NET_GRID_FOR_EACH(pc.grid, grid_starts, grid_entries, points, x, pc.radius, j, d2, {
        sum += occlusion_term(points[j].position.xyz - x, d2, nx, points[j].normal.xyz, pc.radius, pc.area);
    })
    occlusion[i] = occlusion_attribute(sum);
}
