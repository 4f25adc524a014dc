#version 450
#extension GL_GOOGLE_include_directive : require
// One step of the basis' backward recurrence (graph_poly_basis), from the highest order down:
//   dP_k = G_k + alpha dH + beta dP_{k+2},   dH = L~^T dP_{k+1} (a GEMM), alpha = alpha_k, beta = beta_{k+1}
// where G_k is block k of the stacked output's gradient [rows, (K + 1) C]. With WRITE_U it also writes
// u_scale dP_k (u_scale = alpha_{k-1}) into block k - 1 of U [rows, K C], so that dL~ = U [P_0 | .. | P_{K-1}]^T is
// one GEMM. 2-D grid as basis_step.comp.
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_H = false;
layout(constant_id = 1) const bool HAS_D2 = false;
layout(constant_id = 2) const bool WRITE_U = false;
layout(std430, binding = 0) readonly buffer G { float g[]; };
layout(std430, binding = 1) readonly buffer H { float h[]; };    // G again (never read) without HAS_H
layout(std430, binding = 2) readonly buffer D2 { float d2[]; };  // G again (never read) without HAS_D2
layout(std430, binding = 3) writeonly buffer DP { float dp[]; };
layout(std430, binding = 4) writeonly buffer U { float u[]; };   // DP again (not written here) without WRITE_U
layout(push_constant) uniform Push {
  uint rows, c;
  uint g_stride, g_offset;  // floats per row of G, first column of block k
  uint u_stride, u_offset;  // floats per row of U, first column of block k - 1
  float alpha, beta, u_scale;
} pc;
void main() {
  uint row = gl_WorkGroupID.y + gl_WorkGroupID.z * gl_NumWorkGroups.y;
  uint col = gl_GlobalInvocationID.x;
  if (row >= pc.rows || col >= pc.c) return;
  uint i = row * pc.c + col;
  float v = g[row * pc.g_stride + pc.g_offset + col];
  if (HAS_H) v += pc.alpha * h[i];
  if (HAS_D2) v += pc.beta * d2[i];
  dp[i] = v;
  if (WRITE_U) u[row * pc.u_stride + pc.u_offset + col] = pc.u_scale * v;
}
