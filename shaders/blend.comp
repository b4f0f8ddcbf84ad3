#version 430
// One invocation per coordinate r of the pose: blended[r] = neutral[r] + the sum over row r of
// the sparse deltas (CSR: row_starts, columns, values) times the weights.
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer RowStarts { uint row_starts[]; };
layout(std430, binding = 1) readonly buffer Columns { uint columns[]; };
layout(std430, binding = 2) readonly buffer Values { float values[]; };
layout(std430, binding = 3) readonly buffer Weights { float weights[]; };
layout(std430, binding = 4) readonly buffer Neutral { float neutral[]; };
layout(std430, binding = 5) writeonly buffer Blended { float blended[]; };

uniform uint u_rows;

void main() {
    uint row = gl_GlobalInvocationID.x;
    if (row >= u_rows) {
        return;
    }
    float sum = 0.0;
    for (uint k = row_starts[row]; k < row_starts[row + 1u]; ++k) {
        sum += values[k] * weights[columns[k]];
    }
    blended[row] = neutral[row] + sum;
}
