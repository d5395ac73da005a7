#version 460
// The learned effect averaged over several sets of fixed samples (the
// sample-set mean, src/render/sample_set_mean.rs): the first set wrote the
// effect buffer, each further set its own image; one dispatch reads them
// all and writes their mean into the effect buffer. It sums in set order,
// as `sample_set_mean` in src/core/sample_sets.rs (the CPU oracle) does.

layout(local_size_x = 8, local_size_y = 8) in;

// Further sets bound (1 .. MAX_SAMPLE_SETS - 1); bindings past them hold
// a repeat of the first and are not read.
layout(constant_id = 0) const uint FURTHER = 1;

layout(set = 0, binding = 0, rgba32f) uniform image2D mean_image;
layout(set = 0, binding = 1, rgba32f) uniform readonly image2D set1;
layout(set = 0, binding = 2, rgba32f) uniform readonly image2D set2;
layout(set = 0, binding = 3, rgba32f) uniform readonly image2D set3;
layout(set = 0, binding = 4, rgba32f) uniform readonly image2D set4;
layout(set = 0, binding = 5, rgba32f) uniform readonly image2D set5;
layout(set = 0, binding = 6, rgba32f) uniform readonly image2D set6;
layout(set = 0, binding = 7, rgba32f) uniform readonly image2D set7;

layout(push_constant) uniform Constants {
    uint width;
    uint height;
} pc;

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= int(pc.width) || p.y >= int(pc.height)) return;
    vec4 sum = imageLoad(mean_image, p);
    if (FURTHER >= 1u) sum += imageLoad(set1, p);
    if (FURTHER >= 2u) sum += imageLoad(set2, p);
    if (FURTHER >= 3u) sum += imageLoad(set3, p);
    if (FURTHER >= 4u) sum += imageLoad(set4, p);
    if (FURTHER >= 5u) sum += imageLoad(set5, p);
    if (FURTHER >= 6u) sum += imageLoad(set6, p);
    if (FURTHER >= 7u) sum += imageLoad(set7, p);
    imageStore(mean_image, p, sum * (1.0 / float(FURTHER + 1u)));
}
