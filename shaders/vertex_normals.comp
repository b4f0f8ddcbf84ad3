#version 430
// One invocation per vertex: the sum of the normals of the triangles around it (CSR:
// face_starts, faces), which the mesh shader normalises.
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer FaceStarts { uint face_starts[]; };
layout(std430, binding = 1) readonly buffer Faces { uint faces[]; };
layout(std430, binding = 2) readonly buffer FaceNormals { float face_normals[]; };
layout(std430, binding = 3) writeonly buffer Normals { float normals[]; };

uniform uint u_vertices;

void main() {
    uint vertex = gl_GlobalInvocationID.x;
    if (vertex >= u_vertices) {
        return;
    }
    vec3 sum = vec3(0.0);
    for (uint k = face_starts[vertex]; k < face_starts[vertex + 1u]; ++k) {
        uint face = faces[k];
        sum += vec3(face_normals[3u * face], face_normals[3u * face + 1u],
                    face_normals[3u * face + 2u]);
    }
    normals[3u * vertex] = sum.x;
    normals[3u * vertex + 1u] = sum.y;
    normals[3u * vertex + 2u] = sum.z;
}
