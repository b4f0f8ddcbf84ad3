#version 330 core
// Depth alone (box selection's visibility test): the same position as mesh.vert, op for op, so
// the same depths.

in vec3 in_position;

uniform mat4 u_view;
uniform mat4 u_projection;

void main() {
    vec4 position = u_view * vec4(in_position, 1.0);
    gl_Position = u_projection * position;
}
