#version 450
#extension GL_GOOGLE_include_directive : require
// The degree term of the Laplacian's gradient: with S = D^-1/2 A D^-1/2 and out = c0 I - c1 S,
//   dLoss/dd_i = q_i = (c1 / 2) r_i^3 sum_j r_j (G_ij A_ij + G_ji A_ji),   r = D^-1/2, G = dLoss/dout,
// one invocation per row i (its row and its column of G and A).
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer G { float g[]; };
layout(std430, binding = 1) readonly buffer A { float a[]; };
layout(std430, binding = 2) readonly buffer R { float r[]; };
layout(std430, binding = 3) writeonly buffer Q { float q[]; };
layout(push_constant) uniform Push { uint rows; uint n; float c1; } pc;
void main() {
  uint row = linear_invocation();  // b n + i
  if (row >= pc.rows) return;
  uint i = row % pc.n;
  uint first = row - i;            // b n
  uint row_base = row * pc.n, col_base = first * pc.n + i;
  float acc = 0.0;
  for (uint j = 0; j < pc.n; ++j) {
    uint ij = row_base + j, ji = col_base + j * pc.n;
    acc += r[first + j] * (g[ij] * a[ij] + g[ji] * a[ji]);
  }
  float ri = r[row];
  q[row] = 0.5 * pc.c1 * ri * ri * ri * acc;
}
