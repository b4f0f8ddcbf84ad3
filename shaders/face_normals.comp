#version 430
// One invocation per triangle: its area-weighted normal (b - a) x (c - a), counter-clockwise
// front faces, as blendatten_core.geometry.face_normals.
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer Positions { float positions[]; };
layout(std430, binding = 1) readonly buffer Corners { uint corners[]; };
layout(std430, binding = 2) writeonly buffer FaceNormals { float face_normals[]; };

uniform uint u_faces;

vec3 corner(uint face, uint which) {
    uint vertex = corners[3u * face + which];
    return vec3(positions[3u * vertex], positions[3u * vertex + 1u], positions[3u * vertex + 2u]);
}

void main() {
    uint face = gl_GlobalInvocationID.x;
    if (face >= u_faces) {
        return;
    }
    vec3 a = corner(face, 0u);
    vec3 normal = cross(corner(face, 1u) - a, corner(face, 2u) - a);
    face_normals[3u * face] = normal.x;
    face_normals[3u * face + 1u] = normal.y;
    face_normals[3u * face + 2u] = normal.z;
}
