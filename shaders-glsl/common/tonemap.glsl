// Display transform of the viewer and headless PNGs: exposure, then
// 1 - exp(-x) (smooth highlight roll-off, linear near 0), then the sRGB OETF.
#ifndef DEEPLIGHT_TONEMAP_GLSL
#define DEEPLIGHT_TONEMAP_GLSL

vec3 srgb_encode(vec3 linear) {
    linear = clamp(linear, 0.0, 1.0);
    vec3 lo = linear * 12.92;
    vec3 hi = 1.055 * pow(linear, vec3(1.0 / 2.4)) - 0.055;
    return mix(lo, hi, step(vec3(0.0031308), linear));
}

vec3 tonemap(vec3 radiance, float exposure) {
    return srgb_encode(vec3(1.0) - exp(-max(radiance, vec3(0.0)) * exposure));
}

#endif
