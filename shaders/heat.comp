#version 430
// One invocation per vertex, in two passes over the pose and a reference pose.  Pass 0: each
// vertex's motion |p - r| into the heat buffer, and the largest into `largest` (as uint bits:
// non-negative floats order as their bits do).  Pass 1: the motion mapped to 0..1 on the heat
// map's log scale, whose top is u_scale (or, when it is negative, the largest motion), as
// app/renderer.py's heat_values.
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer Positions { float positions[]; };
layout(std430, binding = 1) readonly buffer Reference { float reference[]; };
layout(std430, binding = 2) buffer Heat { float heat[]; };
layout(std430, binding = 3) buffer Largest { uint largest; };

uniform uint u_vertices;
uniform uint u_pass;
uniform float u_scale;
uniform float u_range;  // HEAT_RANGE: the scale over the coldest motion shown

void main() {
    uint vertex = gl_GlobalInvocationID.x;
    if (vertex >= u_vertices) {
        return;
    }
    if (u_pass == 0u) {
        vec3 p = vec3(positions[3u * vertex], positions[3u * vertex + 1u],
                      positions[3u * vertex + 2u]);
        vec3 r = vec3(reference[3u * vertex], reference[3u * vertex + 1u],
                      reference[3u * vertex + 2u]);
        float motion = length(p - r);
        heat[vertex] = motion;
        atomicMax(largest, floatBitsToUint(motion));
        return;
    }
    float scale = u_scale >= 0.0 ? u_scale : uintBitsToFloat(largest);
    if (!(scale > 0.0)) {
        heat[vertex] = 0.0;
        return;
    }
    float low = scale / u_range;
    heat[vertex] = clamp(log(max(heat[vertex], low) / low) / log(u_range), 0.0, 1.0);
}
