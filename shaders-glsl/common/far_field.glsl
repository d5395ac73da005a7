#ifndef FAR_FIELD_GLSL
#define FAR_FIELD_GLSL
// The ground's effect beyond the object's reach (src/core/far_field.rs,
// FarField::network_weight): the network's weight at ground point x, 1
// within reach of the object's box, smoothstep to 0 over the band.
// far_lo: xyz box min, w reach; far_hi: xyz box max, w band (0: off, 1).
float far_network_weight(vec3 x, vec4 far_lo, vec4 far_hi) {
    if (far_hi.w <= 0.0) return 1.0;
    float d = length(clamp(x, far_lo.xyz, far_hi.xyz) - x);
    return 1.0 - smoothstep(far_lo.w, far_lo.w + far_hi.w, d);
}
#endif
