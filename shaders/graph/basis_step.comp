#version 450
#extension GL_GOOGLE_include_directive : require
// One step of the basis' forward recurrence (graph_poly_basis): v = alpha a + beta b (a = L~ P_k from a GEMM,
// b = P_{k-1}; v = a without HAS_B), written to block `offset / c` of the stacked output [rows, (K + 1) C] and, with
// WRITE_Y, to y [rows, C] as the next GEMM's operand. Blocks 0 and 1 are plain copies of X and L~ X (alpha = 1).
// 2-D grid (x: channel, y and z: row), so no index is divided.
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_B = false;
layout(constant_id = 1) const bool WRITE_Y = false;
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) readonly buffer B { float b[]; };  // a again (never read) without HAS_B
layout(std430, binding = 2) writeonly buffer Y { float y[]; };  // the stacked output again (not written here) without WRITE_Y
layout(std430, binding = 3) writeonly buffer Stacked { float stacked[]; };
layout(push_constant) uniform Push { uint rows, c, stride, offset; float alpha, beta; } pc;
void main() {
  uint row = gl_WorkGroupID.y + gl_WorkGroupID.z * gl_NumWorkGroups.y;
  uint col = gl_GlobalInvocationID.x;
  if (row >= pc.rows || col >= pc.c) return;
  uint i = row * pc.c + col;
  float v = pc.alpha * a[i];
  if (HAS_B) v += pc.beta * b[i];
  if (WRITE_Y) y[i] = v;
  stacked[row * pc.stride + pc.offset + col] = v;
}
