#version 450
#extension GL_GOOGLE_include_directive : require
// y = alpha x + beta I for every [n, n] matrix of the batch (the rescaled Laplacian 2 L / lambda_max - I). Grid
// as laplacian.comp.
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) writeonly buffer Y { float y[]; };
layout(push_constant) uniform Push { uint n; float alpha; float beta; } pc;
void main() {
  uint i = gl_WorkGroupID.y, j = gl_GlobalInvocationID.x;
  if (j >= pc.n) return;
  uint row = gl_WorkGroupID.z * pc.n + i;  // b n + i
  uint idx = row * pc.n + j;
  y[idx] = pc.alpha * x[idx] + (i == j ? pc.beta : 0.0);
}
