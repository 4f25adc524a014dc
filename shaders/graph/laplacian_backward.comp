#version 450
#extension GL_GOOGLE_include_directive : require
// dLoss/dA_ij = q_i - c1 r_i G_ij r_j: the direct term through S = D^-1/2 A D^-1/2 plus the degree term q_i of
// laplacian_backward_reduce.comp (d_i sums row i of A). Grid as laplacian.comp.
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer G { float g[]; };
layout(std430, binding = 1) readonly buffer R { float r[]; };
layout(std430, binding = 2) readonly buffer Q { float q[]; };
layout(std430, binding = 3) writeonly buffer GradA { float ga[]; };
layout(push_constant) uniform Push { uint n; float c1; } pc;
void main() {
  uint i = gl_WorkGroupID.y, j = gl_GlobalInvocationID.x;
  if (j >= pc.n) return;
  uint row = gl_WorkGroupID.z * pc.n + i;  // b n + i
  uint idx = row * pc.n + j;
  ga[idx] = q[row] - pc.c1 * r[row] * g[idx] * r[row - i + j];
}
