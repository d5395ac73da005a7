// Building blocks of the network passes (src/render/network/, docs/gpu-network.md):
// LeakyReLU, a culling neighbour search and the kernel MLP of a Monte Carlo
// convolution, evaluated exactly as src/net/mcconv.rs does.
//
// Include after hash_grid.glsl. For the kernel MLP a shader defines NET_B
// (the block size B, a constant or specialisation constant) and NET_KB
// (blocks held at once), and declares a readonly buffer `wt[]` holding the
// network's weights, before including this file.
#ifndef DEEPLIGHT_NET_GLSL
#define DEEPLIGHT_NET_GLSL

// LeakyReLU slope of src/net/layers.rs (LEAKY_SLOPE).
#define NET_LEAKY_SLOPE 0.2

float net_lrelu(float x) {
    return x >= 0.0 ? x : NET_LEAKY_SLOPE * x;
}

#ifdef NET_B
// The kernel MLP's weights of NET_KB blocks, loaded into private arrays
// once per thread (net_load_kernel, in uniform control flow): read from
// the storage buffer inside the neighbour loop, llvmpipe would reload every
// weight for every pair (about 3x slower there).
float net_k1[NET_KB * 4u * NET_B]; // per slot: W1 rows x, y, z, then b1
float net_k2[NET_KB * NET_B * NET_B];
float net_k2b[NET_KB * NET_B];
float net_k3[NET_KB * NET_B * NET_B];
float net_k3b[NET_KB * NET_B];

// Loads block b of a kernel MLP with n = blocks * B neurons into `slot`:
//   h1 = relu(off W1 + b1) (the block's B columns of W1 [3, n]),
//   h2 = relu(h1 W2[b] + b2[b]), h3 = h2 W3[b] + b3[b]   (W2, W3 [blocks, B, B]).
// w1..b3: offsets into wt[].
void net_load_kernel(uint slot, uint b, uint n, uint w1, uint b1, uint w2, uint b2, uint w3,
                     uint b3) {
    [[unroll]] for (uint i = 0u; i < NET_B; ++i) {
        uint c = b * NET_B + i;
        net_k1[(slot * 4u + 0u) * NET_B + i] = wt[w1 + c];
        net_k1[(slot * 4u + 1u) * NET_B + i] = wt[w1 + n + c];
        net_k1[(slot * 4u + 2u) * NET_B + i] = wt[w1 + 2u * n + c];
        net_k1[(slot * 4u + 3u) * NET_B + i] = wt[b1 + c];
        net_k2b[slot * NET_B + i] = wt[b2 + c];
        net_k3b[slot * NET_B + i] = wt[b3 + c];
    }
    [[unroll]] for (uint i = 0u; i < NET_B * NET_B; ++i) {
        net_k2[slot * NET_B * NET_B + i] = wt[w2 + b * NET_B * NET_B + i];
        net_k3[slot * NET_B * NET_B + i] = wt[w3 + b * NET_B * NET_B + i];
    }
}

// Kernel values of the block in `slot` at the offset `off` ((y_j - x) / r,
// in the unit ball). Output o of block b is kernel output b * B + o.
void net_kernel_eval(vec3 off, uint slot, out float h3[NET_B]) {
    float h1[NET_B];
    [[unroll]] for (uint i = 0u; i < NET_B; ++i) {
        uint r = slot * 4u * NET_B + i;
        float s = off.x * net_k1[r] + off.y * net_k1[r + NET_B] + off.z * net_k1[r + 2u * NET_B];
        h1[i] = max(s + net_k1[r + 3u * NET_B], 0.0);
    }
    float h2[NET_B];
    [[unroll]] for (uint o = 0u; o < NET_B; ++o) {
        float s = 0.0;
        [[unroll]] for (uint i = 0u; i < NET_B; ++i)
            s += h1[i] * net_k2[(slot * NET_B + i) * NET_B + o];
        h2[o] = max(s + net_k2b[slot * NET_B + o], 0.0);
    }
    [[unroll]] for (uint o = 0u; o < NET_B; ++o) {
        float s = 0.0;
        [[unroll]] for (uint i = 0u; i < NET_B; ++i)
            s += h2[i] * net_k3[(slot * NET_B + i) * NET_B + o];
        h3[o] = s + net_k3b[slot * NET_B + o];
    }
}
#endif

// Whether a search around q is meaningful: q finite and its cell
// coordinates far from int overflow (the CPU's search skips non-finite
// queries; positions beyond ~1e9 cells have no neighbours in practice).
bool net_searchable(vec3 q, GridParams gp) {
    return all(lessThan(abs(q * gp.inv_cell), vec3(1.0e9)));
}

// GRID_FOR_EACH of hash_grid.glsl — the same grid, the same points in the
// same order, the same exact distance test, so exactly the same neighbours —
// except that the cells of the bounding cube that the ball cannot reach
// are skipped before their bucket is looked up (with a safety margin far
// above the rounding of the cell coordinates). With the radius twice the
// cell size that is about half of them; an empty cell costs two loads.
#define NET_GRID_FOR_EACH(GP, STARTS, ENTRIES, POINTS, Q, RADIUS, J, D2, BODY)               \
    NET_GRID_FOR_EACH_BELOW(GP, STARTS, ENTRIES, POINTS, Q, RADIUS, 0xffffffffu, J, D2, BODY)

// NET_GRID_FOR_EACH (above) over the entries of each bucket with an index
// below END only: the entries are sorted by index, so the bucket's loop
// stops at the first J >= END (a set whose points from END on can be left
// out). NET_GRID_FOR_EACH is this with no END.
#define NET_GRID_FOR_EACH_BELOW(GP, STARTS, ENTRIES, POINTS, Q, RADIUS, END, J, D2, BODY)    \
    {                                                                                      \
        precise float net_r2_ = (RADIUS) * (RADIUS);                                       \
        ivec3 net_lo_ = grid_cell((Q) - vec3(RADIUS), (GP).inv_cell);                      \
        ivec3 net_hi_ = grid_cell((Q) + vec3(RADIUS), (GP).inv_cell);                      \
        vec3 net_q_ = (Q) * (GP).inv_cell;                                                 \
        float net_rc_ = (RADIUS) * (GP).inv_cell;                                          \
        float net_rc2_ = net_rc_ * net_rc_ * 1.001 + 1e-3;                                 \
        for (int net_z_ = net_lo_.z; net_z_ <= net_hi_.z; ++net_z_) {                      \
            float net_dz_ = max(max(float(net_z_) - net_q_.z, net_q_.z - float(net_z_ + 1)), 0.0); \
            for (int net_y_ = net_lo_.y; net_y_ <= net_hi_.y; ++net_y_) {                  \
                float net_dy_ = max(max(float(net_y_) - net_q_.y, net_q_.y - float(net_y_ + 1)), 0.0); \
                float net_dyz_ = net_dy_ * net_dy_ + net_dz_ * net_dz_;                    \
                if (net_dyz_ > net_rc2_) continue;                                         \
                for (int net_x_ = net_lo_.x; net_x_ <= net_hi_.x; ++net_x_) {              \
                    float net_dx_ = max(max(float(net_x_) - net_q_.x, net_q_.x - float(net_x_ + 1)), 0.0); \
                    if (net_dx_ * net_dx_ + net_dyz_ > net_rc2_) continue;                 \
                    ivec3 net_c_ = ivec3(net_x_, net_y_, net_z_);                          \
                    uint net_b_ = grid_bucket(net_c_, (GP).bucket_mask);                   \
                    uint net_end_ = STARTS[net_b_ + 1u];                                   \
                    for (uint net_e_ = STARTS[net_b_]; net_e_ < net_end_; ++net_e_) {      \
                        uint J = ENTRIES[net_e_];                                          \
                        if (J >= (END)) break;                                             \
                        vec3 net_p_ = POINTS[J].position.xyz;                              \
                        float D2 = grid_distance2(net_p_, (Q));                            \
                        if (D2 < net_r2_ && grid_cell(net_p_, (GP).inv_cell) == net_c_) { BODY } \
                    }                                                                      \
                }                                                                          \
            }                                                                              \
        }                                                                                  \
    }

#endif
