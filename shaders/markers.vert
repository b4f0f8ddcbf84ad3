#version 330 core
// Selected vertices as round screen-space markers, coloured by which axes are selected.

in vec3 in_position;
in vec3 in_axes;    // 1 for each selected axis (x, y, z)
in float in_weight; // soft-selection weight in (0, 1]

uniform mat4 u_view;
uniform mat4 u_projection;
uniform float u_point_size;  // pixels

out vec3 v_axes;
out float v_weight;

void main() {
    gl_Position = u_projection * u_view * vec4(in_position, 1.0);
    // Drawn slightly in front of the surface they sit on.
    gl_Position.z -= 1e-3 * gl_Position.w;
    gl_PointSize = u_point_size;
    v_axes = in_axes;
    v_weight = in_weight;
}
