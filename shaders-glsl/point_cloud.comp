#version 460
#extension GL_GOOGLE_include_directive : require
// Evaluates the fixed surface samples on this frame's animated triangles
// (object samples; ground samples hold their (x, z) directly):
// barycentric position and normalised barycentric vertex normal (the face
// normal when the vertex normals cancel), exactly as SurfaceSample::evaluate.
#include "points.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std430) readonly buffer Vertices { float vertex_data[]; }; // 6 floats: position, normal
layout(set = 0, binding = 1, std430) readonly buffer Indices { uint indices[]; };
layout(set = 0, binding = 2, std430) readonly buffer Samples { SurfaceSample samples[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Points { CloudPoint points[]; };

layout(push_constant) uniform Constants {
    uint sample_count;
    uint pad0;
    uint pad1;
    uint pad2;
} pc;

vec3 vertex_attr(uint vertex, uint offset) {
    uint b = vertex * 6u + offset;
    return vec3(vertex_data[b], vertex_data[b + 1u], vertex_data[b + 2u]);
}

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.sample_count) return;
    SurfaceSample s = samples[i];
    if (s.part == PART_GROUND) {
        // The ground is static and flat: its samples store (x, z) directly.
        points[i].position = vec4(s.u, 0.0, s.v, float(PART_GROUND));
        points[i].normal = vec4(0.0, 1.0, 0.0, 0.0);
        return;
    }
    uint t = s.triangle * 3u;
    uint a = indices[t];
    uint b = indices[t + 1u];
    uint c = indices[t + 2u];
    float w = 1.0 - s.u - s.v;
    vec3 pa = vertex_attr(a, 0u), pb = vertex_attr(b, 0u), pc3 = vertex_attr(c, 0u);
    vec3 p = pa * w + pb * s.u + pc3 * s.v;
    vec3 n = vertex_attr(a, 3u) * w + vertex_attr(b, 3u) * s.u + vertex_attr(c, 3u) * s.v;
    float len2 = dot(n, n);
    if (len2 > 1e-20) {
        n *= inversesqrt(len2);
    } else {
        vec3 face = cross(pb - pa, pc3 - pa);
        float f2 = dot(face, face);
        n = f2 > 0.0 ? face * inversesqrt(f2) : vec3(0.0, 1.0, 0.0);
    }
    points[i].position = vec4(p, float(s.part));
    points[i].normal = vec4(n, 0.0);
}
