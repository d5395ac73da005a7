#version 460
// Depth-only render of the scene into one shadow-map layer.
layout(push_constant) uniform Draw { mat4 view_proj; } draw;
layout(location = 0) in vec3 in_position;

void main() {
    gl_Position = draw.view_proj * vec4(in_position, 1.0);
}
