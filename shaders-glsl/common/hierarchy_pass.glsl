// Shared declarations of the point-hierarchy pass (src/render/point_hierarchy.rs,
// docs/gpu-hierarchy.md): one descriptor-set layout and one push-constant
// block for all its shaders. Each descriptor set is bound for one input set s
// (its points, ids and grid) and its output set s + 1 (Poisson levels).
#ifndef DEEPLIGHT_HIERARCHY_PASS_GLSL
#define DEEPLIGHT_HIERARCHY_PASS_GLSL

#include "points.glsl"
#include "hash_grid.glsl"
#include "hash.glsl"

// Mirrored by src/render/point_hierarchy.rs (tests/gpu_hierarchy.rs checks).
#define MAX_POISSON_ROUNDS 32u
#define SCAN_ITEMS 16u
#define SCAN_BLOCK 1024u
// args[] layout (uvec4): [0, POINT_SETS): per set (ceil(count / SCAN_BLOCK), 1, 1, 0);
// then per Poisson level l, MAX_POISSON_ROUNDS + 1 round slots (slot r:
// dispatch of round r, r >= 1; round 0 dispatches from SetCounts; slot
// MAX_POISSON_ROUNDS is armed by the last round, never dispatched);
// then per level MAX_POISSON_ROUNDS + 1 stat slots (x of slot r < MAX: points
// accepted in round r; x of slot MAX: 1 if points were left undecided).
#define ROUND_ARGS_BASE 5u
#define SCAN_GRID 0u
#define SCAN_COMPACT 1u

layout(set = 0, binding = 0, std430) buffer Counts { SetCounts counts; };
layout(set = 0, binding = 1, std430) buffer Args { uvec4 args[]; };
layout(set = 0, binding = 2, std430) buffer InPoints { CloudPoint in_points[]; };
layout(set = 0, binding = 3, std430) buffer InIds { uint in_ids[]; };
layout(set = 0, binding = 4, std430) buffer GridStarts { uint grid_starts[]; };
layout(set = 0, binding = 5, std430) buffer GridEntries { uint grid_entries[]; };
layout(set = 0, binding = 6, std430) buffer OutPoints { CloudPoint out_points[]; };
layout(set = 0, binding = 7, std430) buffer OutIds { uint out_ids[]; };
// Accept flags of the input set's points by index (capacity + 1 entries;
// scanned in place into the output offsets by the compaction).
layout(set = 0, binding = 8, std430) buffer Accepted { uint accepted[]; };
// The Poisson state by grid entry e (the point grid_entries[e]):
// accepted_e[e] = 1 + the round that accepted it, else 0; rejected_e[e] = 0 or 1.
layout(set = 0, binding = 9, std430) buffer RejectedE { uint rejected_e[]; };
// Grid build scratch: (bucket, slot in bucket) per point; unsorted entries.
layout(set = 0, binding = 10, std430) buffer GridSlots { uvec2 grid_slots[]; };
layout(set = 0, binding = 11, std430) buffer GridTemp { uint grid_temp[]; };
layout(set = 0, binding = 12, std430) buffer BlockSums { uint block_sums[]; };
// The array the scans run over: grid_starts (grid sets) or accepted (Poisson sets).
layout(set = 0, binding = 13, std430) buffer ScanData { uint scan_data[]; };
layout(set = 0, binding = 14, std430) buffer AcceptedE { uint accepted_e[]; };
// Written with the grid (grid_sort), by entry: the point's position and rank,
// so that searches read each cell's points contiguously.
layout(set = 0, binding = 15, std430) buffer SortedPos { vec4 sorted_pos[]; };
layout(set = 0, binding = 16, std430) buffer SortedRank { uint sorted_rank[]; };
// Per entry: the entry of a lower-ranked neighbour that blocked it in the
// last accept phase (NO_ENTRY: none yet).
layout(set = 0, binding = 17, std430) buffer BlockerE { uint blocker_e[]; };
#define NO_ENTRY 0xffffffffu

layout(push_constant) uniform Constants {
    GridParams grid;   // of the input set
    float radius;      // Poisson radius of this level
    uint set_index;    // input set s (= Poisson level l)
    uint round_index;  // Poisson round
    uint scan_n;       // SCAN_GRID: the scan's length (buckets)
    uint scan_mode;    // SCAN_GRID, or SCAN_COMPACT (length = count of set s)
    uint pad0;
    uint pad1;
    uint pad2;
} pc;

uint set_count(uint s) {
    return counts.count[s / 4u][s % 4u];
}

uint round_slot(uint level, uint round_index) {
    return ROUND_ARGS_BASE + level * (MAX_POISSON_ROUNDS + 1u) + round_index;
}

uint stat_slot(uint level, uint round_index) {
    return round_slot(POINT_SETS - 1u + level, round_index);
}

// src/points/mod.rs rank(): lowbias32.
uint point_rank(uint id) {
    return lowbias32(id);
}

// (rank, index) order of src/points/poisson.rs key().
bool key_less(uint rank_a, uint a, uint rank_b, uint b) {
    return rank_a < rank_b || (rank_a == rank_b && a < b);
}

bool is_finite3(vec3 p) {
    uvec3 e = floatBitsToUint(p) & 0x7f800000u;
    return all(notEqual(e, uvec3(0x7f800000u)));
}

// The cell search of GRID_FOR_EACH (same cells, same arithmetic, other
// order) over the input set's grid in entry space: E runs over the grid
// entries of the points within RADIUS of Q (positions from sorted_pos). GRID_ANY_E stops
// at the first E for which COND holds and tells in FOUND whether there was
// one; GRID_EACH_E runs BODY for all.
#define GRID_SEARCH_E_(Q, RADIUS, E, STOP, PRE, BODY)                                     \
    {                                                                                   \
        precise float ge_r2_ = (RADIUS) * (RADIUS);                                     \
        ivec3 ge_lo_ = grid_cell((Q) - vec3(RADIUS), pc.grid.inv_cell);                 \
        ivec3 ge_hi_ = grid_cell((Q) + vec3(RADIUS), pc.grid.inv_cell);                 \
        ivec3 ge_n_ = ge_hi_ - ge_lo_ + 1;                                              \
        /* The query's own cell first (then wrapping round): early stops sooner. */    \
        ivec3 ge_q_ = clamp(grid_cell((Q), pc.grid.inv_cell), ge_lo_, ge_hi_) - ge_lo_; \
        for (int ge_k_ = 0; ge_k_ < ge_n_.z && !(STOP); ++ge_k_)                        \
        for (int ge_j_ = 0; ge_j_ < ge_n_.y && !(STOP); ++ge_j_)                        \
        for (int ge_i_ = 0; ge_i_ < ge_n_.x && !(STOP); ++ge_i_) {                      \
            ivec3 ge_c_ = ge_lo_ + (ge_q_ + ivec3(ge_i_, ge_j_, ge_k_)) % ge_n_;        \
            uint ge_b_ = grid_bucket(ge_c_, pc.grid.bucket_mask);                       \
            uint ge_end_ = grid_starts[ge_b_ + 1u];                                     \
            for (uint E = grid_starts[ge_b_]; E < ge_end_ && !(STOP); ++E) {            \
                if (!(PRE)) continue;                                                   \
                vec3 ge_p_ = sorted_pos[E].xyz;                                         \
                if (grid_cell(ge_p_, pc.grid.inv_cell) != ge_c_) continue;              \
                if (grid_distance2(ge_p_, (Q)) < ge_r2_) { BODY }                       \
            }                                                                           \
        }                                                                               \
    }

#define GRID_ANY_E(Q, RADIUS, E, COND, FOUND, FOUND_E) \
    FOUND = false;                                     \
    GRID_SEARCH_E_(Q, RADIUS, E, FOUND, COND, { FOUND = true; FOUND_E = E; })

#define GRID_EACH_E(Q, RADIUS, E, BODY) GRID_SEARCH_E_(Q, RADIUS, E, false, true, BODY)

#endif
