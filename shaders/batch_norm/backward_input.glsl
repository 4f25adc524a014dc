// The body of batch_norm/backward_input and batch_norm/backward_input_texels (OPERAND_TEXELS 1: dy, x, y read through
// R32F texel buffers, which lavapipe fetches far faster than storage-buffer loads in a loop).
#ifndef OPERAND_TEXELS
#error "define OPERAND_TEXELS (0 or 1) before including backward_input.glsl"
#endif
// Gradient of batch norm with respect to x, one invocation per element. With BATCH_STATS (Train: the
// statistics depend on x), over the M = N H W values of a channel:
//   dx = rstd * gamma * (dy - sum(dy) / M - xhat * sum(dy * xhat) / M)
// from the per-channel sums of backward_reduce; otherwise (running statistics, constants):
//   dx = dy * gamma / sqrt(running_var + eps).
// With RELU_MASK dy is the gradient of relu(y), zero where the forward's output y was not positive. Without
// HAS_GAMMA, without BATCH_STATS for the sums and without RELU_MASK for y, the bindings hold placeholders that are
// never read.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool BATCH_STATS = false;
layout(constant_id = 2) const bool RELU_MASK = false;
#if OPERAND_TEXELS
layout(binding = 0) uniform samplerBuffer dy_texels;
#define dy_at(i) texelFetch(dy_texels, int(i)).r
#else
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
#define dy_at(i) dy[i]
#endif
#if OPERAND_TEXELS
layout(binding = 1) uniform samplerBuffer x_texels;
#define x_at(i) texelFetch(x_texels, int(i)).r
#else
layout(std430, binding = 1) readonly buffer X { float x[]; };
#define x_at(i) x[i]
#endif
layout(std430, binding = 2) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 3) readonly buffer Mean { float mean[]; };
layout(std430, binding = 4) readonly buffer Stat { float stat[]; };  // rstd with BATCH_STATS, else running_var
layout(std430, binding = 5) readonly buffer SumGradXhat { float sum_dy_xhat[]; };
layout(std430, binding = 6) readonly buffer SumGrad { float sum_dy[]; };
layout(std430, binding = 7) writeonly buffer GradX { float dx[]; };
#if OPERAND_TEXELS
layout(binding = 8) uniform samplerBuffer y_texels;
#define y_at(i) texelFetch(y_texels, int(i)).r
#else
layout(std430, binding = 8) readonly buffer Y { float y[]; };
#define y_at(i) y[i]
#endif
layout(push_constant) uniform Push { uint count; uint c; uint hw; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint ch = (i / pc.hw) % pc.c;
  float g = HAS_GAMMA ? gamma[ch] : 1.0;
  float d = RELU_MASK && y_at(i) <= 0.0 ? 0.0 : dy_at(i);
  if (BATCH_STATS) {
    float r = stat[ch];
    float inv_m = 1.0 / float(pc.count / pc.c);
    float xhat = (x_at(i) - mean[ch]) * r;
    dx[i] = r * g * (d - sum_dy[ch] * inv_m - xhat * sum_dy_xhat[ch] * inv_m);
  } else {
    dx[i] = d * g * inversesqrt(stat[ch] + pc.eps);
  }
}
