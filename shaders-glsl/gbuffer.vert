#version 460
#extension GL_GOOGLE_include_directive : require
// G-buffer: world position, normal, albedo and object id per pixel.
#include "frame.glsl"

layout(set = 0, binding = 0, std140) uniform Frame { FrameUniforms frame; };
layout(push_constant) uniform Draw { vec4 albedo; uint id; } draw;

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 0) out vec3 v_position;
layout(location = 1) out vec3 v_normal;

void main() {
    v_position = in_position;
    v_normal = in_normal;
    gl_Position = frame.view_proj * vec4(in_position, 1.0);
}
