// Point-cloud layouts, mirrored by src/render/point_layouts.rs (std430;
// tests/gpu_layouts.rs checks that they agree).
#ifndef DEEPLIGHT_POINTS_GLSL
#define DEEPLIGHT_POINTS_GLSL

#define PART_OBJECT 0u
#define PART_GROUND 1u

// A fixed surface sample. Object: triangle of the object mesh and the
// barycentric weights of its 2nd and 3rd vertex. Ground: (u, v) = (x, z).
struct SurfaceSample {
    uint triangle;
    float u;
    float v;
    uint part;
};

// A point of the frame's cloud.
struct CloudPoint {
    vec4 position; // xyz world position, w = part (0 object, 1 ground)
    vec4 normal;   // xyz unit normal, w = 0
};

#endif
