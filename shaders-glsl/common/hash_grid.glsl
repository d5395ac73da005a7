// Radius search over a hash grid of one point set. Layout (mirrored on the
// CPU by src/render/point_levels.rs, GridLayout):
//   starts[b] .. starts[b + 1]: the range of bucket b in `entries`
//   entries[e]: a point index of the set, sorted by (bucket, index)
// A bucket may hold several cells (hash collisions), so a visitor checks
// that the point's own cell is the cell being visited: no point is seen
// twice, and the neighbour set is exact (tests compare it to brute force).
// Distances are `precise` (no FMA contraction), summed in the CPU's order,
// so boundary decisions are bit-identical to src/points.
#ifndef DEEPLIGHT_HASH_GRID_GLSL
#define DEEPLIGHT_HASH_GRID_GLSL

ivec3 grid_cell(vec3 p, float inv_cell) {
    return ivec3(floor(p * inv_cell));
}

uint grid_bucket(ivec3 c, uint mask) {
    uvec3 u = uvec3(c);
    return ((u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u)) & mask;
}

float grid_distance2(vec3 a, vec3 b) {
    precise vec3 d = a - b;
    precise float d2 = d.x * d.x + d.y * d.y + d.z * d.z;
    return d2;
}

// Runs BODY for every entry of the bucket of cell C: J the point index of
// POINTS (CloudPoint[]), P its position. The bucket may hold other cells'
// points too (BODY checks). GP: GridParams; STARTS, ENTRIES: the grid.
#define GRID_FOR_EACH_IN_BUCKET(GP, STARTS, ENTRIES, POINTS, C, J, P, BODY)         \
    {                                                                               \
        uint grid_b_ = grid_bucket((C), (GP).bucket_mask);                          \
        uint grid_end_ = STARTS[grid_b_ + 1u];                                      \
        for (uint grid_e_ = STARTS[grid_b_]; grid_e_ < grid_end_; ++grid_e_) {      \
            uint J = ENTRIES[grid_e_];                                              \
            vec3 P = POINTS[J].position.xyz;                                        \
            BODY                                                                    \
        }                                                                           \
    }

// Runs BODY for every point J of POINTS (CloudPoint[]) with squared
// distance D2 < RADIUS² from Q. GP: GridParams; STARTS, ENTRIES: the grid.
#define GRID_FOR_EACH(GP, STARTS, ENTRIES, POINTS, Q, RADIUS, J, D2, BODY)          \
    {                                                                               \
        precise float grid_r2_ = (RADIUS) * (RADIUS);                               \
        ivec3 grid_lo_ = grid_cell((Q) - vec3(RADIUS), (GP).inv_cell);              \
        ivec3 grid_hi_ = grid_cell((Q) + vec3(RADIUS), (GP).inv_cell);              \
        for (int grid_z_ = grid_lo_.z; grid_z_ <= grid_hi_.z; ++grid_z_)            \
        for (int grid_y_ = grid_lo_.y; grid_y_ <= grid_hi_.y; ++grid_y_)            \
        for (int grid_x_ = grid_lo_.x; grid_x_ <= grid_hi_.x; ++grid_x_) {          \
            ivec3 grid_c_ = ivec3(grid_x_, grid_y_, grid_z_);                       \
            GRID_FOR_EACH_IN_BUCKET(GP, STARTS, ENTRIES, POINTS, grid_c_, J, grid_p_, { \
                if (grid_cell(grid_p_, (GP).inv_cell) != grid_c_) continue;         \
                float D2 = grid_distance2(grid_p_, (Q));                            \
                if (D2 < grid_r2_) { BODY }                                         \
            })                                                                      \
        }                                                                           \
    }

#endif
