// Integer hashes shared by the shaders; their CPU twins are named where
// they are used (src/points/mod.rs rank(), src/render/screen_space/cpu.rs
// hash()).
#ifndef DEEPLIGHT_HASH_GLSL
#define DEEPLIGHT_HASH_GLSL

// A 32-bit integer hash (lowbias32, Chris Wellons).
uint lowbias32(uint x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

#endif
