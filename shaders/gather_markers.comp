#version 430
// One invocation per selection marker: its position, copied from the pose into the marker
// buffer (7 floats a marker: position, axes, weight; the CPU writes the axes and weights).
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer Positions { float positions[]; };
layout(std430, binding = 1) readonly buffer Vertices { uint vertices[]; };
layout(std430, binding = 2) buffer Markers { float markers[]; };

uniform uint u_markers;

void main() {
    uint marker = gl_GlobalInvocationID.x;
    if (marker >= u_markers) {
        return;
    }
    uint vertex = vertices[marker];
    for (uint axis = 0u; axis < 3u; ++axis) {
        markers[7u * marker + axis] = positions[3u * vertex + axis];
    }
}
