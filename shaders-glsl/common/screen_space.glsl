// Helpers of the screen-space baselines (SSAO, SSGI, SSSS; docs/screen-space.md).
// The includer declares `frame` (FrameUniforms) first. Every function here
// has a line-by-line twin in src/render/screen_space/cpu.rs (the parity
// oracle): change both together.
#ifndef DEEPLIGHT_SCREEN_SPACE_GLSL
#define DEEPLIGHT_SCREEN_SPACE_GLSL

#include "hash.glsl"

const float SS_PI = 3.14159265358979;

ivec2 ss_size() {
    return ivec2(frame.counts.zw);
}

bool ss_inside(ivec2 q) {
    return q.x >= 0 && q.y >= 0 && q.x < int(frame.counts.z) && q.y < int(frame.counts.w);
}

uint ss_id(vec4 position_id) {
    return uint(position_id.w + 0.5);
}

// World point -> clip space.
vec4 ss_clip(vec3 p) {
    return frame.view_proj * vec4(p, 1.0);
}

// Clip space -> continuous pixel coordinates (pixel (i, j) covers [i, i+1) x [j, j+1)).
vec2 ss_to_pixel(vec4 clip) {
    vec2 ndc = clip.xy / clip.w;
    return (ndc * 0.5 + 0.5) * vec2(frame.counts.zw);
}

// The pixel containing a clip-space point; false when the point is behind
// the camera or outside the image (tested in float before the conversion, so
// huge or NaN coordinates never reach int()).
bool ss_pixel_of(vec4 clip, out ivec2 q) {
    q = ivec2(0);
    if (!(clip.w > 0.0)) return false;
    vec2 f = ss_to_pixel(clip);
    if (!(f.x >= 0.0 && f.y >= 0.0 && f.x < float(frame.counts.z) && f.y < float(frame.counts.w))) return false;
    q = ivec2(floor(f));
    return true;
}

// The view depth of a world point: clip w of the perspective projection.
float ss_view_depth(vec3 p) {
    mat4 m = frame.view_proj;
    return m[0][3] * p.x + m[1][3] * p.y + m[2][3] * p.z + m[3][3];
}

// Pixels per world unit at view depth 1: 0.5 * height * |P11|. The view
// matrix is rigid, so row 1 of view_proj is P11 times a unit vector.
float ss_pixels_per_unit() {
    mat4 m = frame.view_proj;
    vec3 row1 = vec3(m[0][1], m[1][1], m[2][1]);
    return 0.5 * float(frame.counts.w) * length(row1);
}

// cpu.rs hash().
uint ss_hash(uint x) {
    return lowbias32(x);
}

// A fixed per-pixel number in [0, 1) (24 bits, exact in float).
float ss_hash01(ivec2 q, uint salt) {
    uint h = ss_hash(uint(q.x) + ss_hash(uint(q.y) + ss_hash(salt)));
    return float(h >> 8) * (1.0 / 16777216.0);
}

// Pixel offset of tap k of `count` taps spaced `stride` pixels apart,
// centred on 0 (count odd): round(stride * (k - (count - 1) / 2)).
int ss_tap_offset(uint k, uint count, float stride) {
    float centre = float(count - 1u) * 0.5;
    return int(floor(stride * (float(k) - centre) + 0.5));
}

// Unpolarised Fresnel reflectance of a smooth dielectric (eta = n_t / n_i);
// the GLSL twin of reference::sss::fresnel_dielectric.
float ss_fresnel(float cos_i, float eta) {
    if (eta == 1.0) return 0.0;
    cos_i = clamp(cos_i, 0.0, 1.0);
    if (cos_i <= 0.0) return 1.0;
    float sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if (sin2_t >= 1.0) return 1.0;
    float cos_t = sqrt(1.0 - sin2_t);
    float rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    float rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    return clamp(0.5 * (rs * rs + rp * rp), 0.0, 1.0);
}

#endif
