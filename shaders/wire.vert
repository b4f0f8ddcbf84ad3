#version 330 core
// Wireframe overlay: the mesh's edges as lines, pulled slightly towards the camera.

in vec3 in_position;

uniform mat4 u_view;
uniform mat4 u_projection;

void main() {
    gl_Position = u_projection * u_view * vec4(in_position, 1.0);
    gl_Position.z -= 5e-4 * gl_Position.w;
}
