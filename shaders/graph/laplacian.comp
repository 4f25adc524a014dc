#version 450
#extension GL_GOOGLE_include_directive : require
// out_ij = c0 [i == j] - c1 r_i A_ij r_j for every [n, n] matrix of the batch, r = D^-1/2 from degree.comp:
// the normalized Laplacian (c0 = c1 = 1) or the rescaled one (c0 = 2 / lambda_max - 1, c1 = 2 / lambda_max).
// A 3-D grid (x: column j, y: row i, z: matrix b) instead of a flat index: lavapipe has no vector integer division,
// and dividing every index by n cost more than the arithmetic.
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) readonly buffer R { float r[]; };
layout(std430, binding = 2) writeonly buffer Out { float l[]; };
layout(push_constant) uniform Push { uint n; float c0; float c1; } pc;
void main() {
  uint i = gl_WorkGroupID.y, j = gl_GlobalInvocationID.x;
  if (j >= pc.n) return;
  uint row = gl_WorkGroupID.z * pc.n + i;  // b n + i
  uint idx = row * pc.n + j;
  float diag = i == j ? pc.c0 : 0.0;
  l[idx] = diag - pc.c1 * r[row] * a[idx] * r[row - i + j];
}
