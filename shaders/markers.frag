#version 330 core

in vec3 v_axes;
in float v_weight;

uniform vec3 u_all_axes_colour;

out vec4 out_colour;

void main() {
    vec2 offset = gl_PointCoord * 2.0 - 1.0;
    float radius = dot(offset, offset);
    if (radius > 1.0) {
        discard;
    }
    // x red, y green, z blue, mixed for two axes; all three one colour of their own.
    bool all_axes = v_axes.x > 0.5 && v_axes.y > 0.5 && v_axes.z > 0.5;
    vec3 colour = all_axes ? u_all_axes_colour : v_axes * vec3(0.95, 0.85, 0.95);
    // A dark rim keeps markers readable on any skin tone; soft weights fade the fill.
    float rim = smoothstep(0.55, 0.8, radius);
    colour = mix(colour * (0.35 + 0.65 * v_weight), vec3(0.05), rim);
    out_colour = vec4(colour, 1.0);
}
