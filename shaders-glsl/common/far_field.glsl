#ifndef FAR_FIELD_GLSL
#define FAR_FIELD_GLSL
// The ground's effect beyond the object's reach (src/core/far_field.rs,
// FarField::network_weight): the network's weight at ground point x, 1
// within reach of the object's box, smoothstep to 0 over the band.
// far_lo: xyz box min, w reach; far_hi: xyz box max, w band (0: off, 1).
float far_weight_at(float d, vec4 far_lo, vec4 far_hi) {
    if (far_hi.w <= 0.0) return 1.0;
    return 1.0 - smoothstep(far_lo.w, far_lo.w + far_hi.w, d);
}

float far_network_weight(vec3 x, vec4 far_lo, vec4 far_hi) {
    return far_weight_at(length(clamp(x, far_lo.xyz, far_hi.xyz) - x), far_lo, far_hi);
}

// GI's bounce grid (far_field_bounce.comp; BounceGrid in
// src/core/far_field.rs): `side` x `side` texels over the ground square
// [-half, half]^2, row-major, x along a row, z down the rows; rgb the
// object's bounce light, a the distance to the object's nearest L0 point
// (GI measures its reach from the surface, not the box).
vec3 far_grid_texel_centre(uint t, uint side, float half_size) {
    float h = 2.0 * half_size / float(side);
    return vec3(-half_size + (float(t % side) + 0.5) * h, 0.0,
                -half_size + (float(t / side) + 0.5) * h);
}

// The bilinear footprint of ground point x: four texel indices and their
// weights (clamped to the texel centres at the edges).
void far_grid_footprint(vec3 x, uint side, float half_size, out uvec4 idx, out vec4 w) {
    float h = 2.0 * half_size / float(side);
    vec2 f = clamp((x.xz + half_size) / h - 0.5, vec2(0.0), vec2(float(side - 1u)));
    uvec2 i0 = min(uvec2(floor(f)), uvec2(side - 1u));
    uvec2 i1 = min(i0 + 1u, uvec2(side - 1u));
    vec2 t = f - vec2(i0);
    idx = uvec4(i0.y * side + i0.x, i0.y * side + i1.x, i1.y * side + i0.x, i1.y * side + i1.x);
    w = vec4((1.0 - t.x) * (1.0 - t.y), t.x * (1.0 - t.y), (1.0 - t.x) * t.y, t.x * t.y);
}

#ifdef FAR_GRID_DECLARED
// The grid's value at ground point x; the including shader declares
// `far_grid` (vec4: [0] = (half, side, 0, 0), then the texels).
vec4 far_grid_bilinear(vec3 x) {
    vec4 header = far_grid[0];
    uvec4 idx;
    vec4 w;
    far_grid_footprint(x, uint(header.y), header.x, idx, w);
    return w.x * far_grid[1u + idx.x] + w.y * far_grid[1u + idx.y]
         + w.z * far_grid[1u + idx.z] + w.w * far_grid[1u + idx.w];
}
#endif
#endif
