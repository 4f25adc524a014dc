#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of batch norm with respect to x, one invocation per element. With BATCH_STATS (Train: the
// statistics depend on x), over the M = N H W values of a channel:
//   dx = rstd * gamma * (dy - sum(dy) / M - xhat * sum(dy * xhat) / M)
// from the per-channel sums of backward_reduce; otherwise (running statistics, constants):
//   dx = dy * gamma / sqrt(running_var + eps).
// Without HAS_GAMMA, and without BATCH_STATS for the sums, the bindings hold placeholders that are never read.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool BATCH_STATS = false;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 3) readonly buffer Mean { float mean[]; };
layout(std430, binding = 4) readonly buffer Stat { float stat[]; };  // rstd with BATCH_STATS, else running_var
layout(std430, binding = 5) readonly buffer SumGradXhat { float sum_dy_xhat[]; };
layout(std430, binding = 6) readonly buffer SumGrad { float sum_dy[]; };
layout(std430, binding = 7) writeonly buffer GradX { float dx[]; };
layout(push_constant) uniform Push { uint count; uint c; uint hw; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint ch = (i / pc.hw) % pc.c;
  float g = HAS_GAMMA ? gamma[ch] : 1.0;
  if (BATCH_STATS) {
    float r = stat[ch];
    float inv_m = 1.0 / float(pc.count / pc.c);
    float xhat = (x[i] - mean[ch]) * r;
    dx[i] = r * g * (dy[i] - sum_dy[ch] * inv_m - xhat * sum_dy_xhat[ch] * inv_m);
  } else {
    dx[i] = dy[i] * g * inversesqrt(stat[ch] + pc.eps);
  }
}
