#version 450
#extension GL_GOOGLE_include_directive : require
// r_i = d_i^-1/2 with d_i = sum_j A_ij, one invocation per row of the [rows, n] view of A; 0 where d_i <= 0
// (an isolated node keeps its row of the identity in L).
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) writeonly buffer R { float r[]; };
layout(push_constant) uniform Push { uint rows; uint n; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.n;
  float d = 0.0;
  for (uint j = 0; j < pc.n; ++j) d += a[base + j];
  r[row] = d > 0.0 ? inversesqrt(d) : 0.0;
}
