#version 460
#extension GL_GOOGLE_include_directive : require
#include "frame.glsl"

layout(set = 0, binding = 0, std140) uniform Frame { FrameUniforms frame; };
layout(push_constant) uniform Draw { vec4 albedo; uint id; } draw;

layout(location = 0) in vec3 v_position;
layout(location = 1) in vec3 v_normal;
layout(location = 0) out vec4 out_position; // xyz world position, w = object id (0: nothing)
layout(location = 1) out vec4 out_normal;   // xyz unit normal facing the camera
layout(location = 2) out vec4 out_albedo;   // rgb linear albedo

void main() {
    vec3 n = v_normal;
    float len = length(n);
    n = len > 1e-12 ? n / len : vec3(0.0, 1.0, 0.0);
    // Surfaces are two-sided: shade the side the camera sees.
    if (dot(n, frame.camera_position.xyz - v_position) < 0.0) n = -n;
    out_position = vec4(v_position, float(draw.id));
    out_normal = vec4(n, 0.0);
    out_albedo = vec4(draw.albedo.rgb, 1.0);
}
