#version 450
#extension GL_GOOGLE_include_directive : require
// Layer norm's dgamma = sum over rows of dy * xhat and dbeta = sum over rows of dy (GPU-profile kernel):
// a workgroup covers 32 columns with 8 invocations per column striding over the rows, so that loads along a
// row are coalesced; the 8 partial sums per column meet in shared memory.
#include "index.glsl"
layout(local_size_x = 32, local_size_y = 8) in;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Mean { float mean[]; };
layout(std430, binding = 3) readonly buffer Rstd { float rstd[]; };
layout(std430, binding = 4) writeonly buffer GradGamma { float dgamma[]; };
layout(std430, binding = 5) writeonly buffer GradBeta { float dbeta[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
shared vec2 partial[8][32];
void main() {
  uint lx = gl_LocalInvocationID.x, ly = gl_LocalInvocationID.y;
  uint c = linear_workgroup() * 32 + lx;
  vec2 acc = vec2(0.0);
  if (c < pc.cols) {
    for (uint r = ly; r < pc.rows; r += 8) {
      uint i = r * pc.cols + c;
      acc += vec2(dy[i] * (x[i] - mean[r]) * rstd[r], dy[i]);
    }
  }
  partial[ly][lx] = acc;
  barrier();
  if (ly == 0 && c < pc.cols) {
    vec2 total = vec2(0.0);
    for (uint k = 0; k < 8; ++k) total += partial[k][lx];
    dgamma[c] = total.x;
    dbeta[c] = total.y;
  }
}
