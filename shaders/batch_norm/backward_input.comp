#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "batch_norm/backward_input_texels" (cmake/shaders.cmake).
// Gradient of batch norm with respect to x, one invocation per element. With BATCH_STATS (Train: the
// statistics depend on x), over the M = N H W values of a channel:
//   dx = rstd * gamma * (dy - sum(dy) / M - xhat * sum(dy * xhat) / M)
// from the per-channel sums of backward_reduce; otherwise (running statistics, constants):
//   dx = dy * gamma / sqrt(running_var + eps).
// With RELU_MASK dy is the gradient of relu(y), zero where the forward's output y was not positive. Without
// HAS_GAMMA, without BATCH_STATS for the sums and without RELU_MASK for y, the bindings hold placeholders that are
// never read.
#include "operands.glsl"
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool BATCH_STATS = false;
layout(constant_id = 2) const bool RELU_MASK = false;
FLOAT_INPUT(0, GradY, dy);
FLOAT_INPUT(1, X, x);
layout(std430, binding = 2) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 3) readonly buffer Mean { float mean[]; };
layout(std430, binding = 4) readonly buffer Stat { float stat[]; };  // rstd with BATCH_STATS, else running_var
layout(std430, binding = 5) readonly buffer SumGradXhat { float sum_dy_xhat[]; };
layout(std430, binding = 6) readonly buffer SumGrad { float sum_dy[]; };
layout(std430, binding = 7) writeonly buffer GradX { float dx[]; };
FLOAT_INPUT(8, Y, y);
layout(push_constant) uniform Push { uint count; uint c; uint hw; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint ch = (i / pc.hw) % pc.c;
  float g = HAS_GAMMA ? gamma[ch] : 1.0;
  float d = RELU_MASK && LOAD(y, i) <= 0.0 ? 0.0 : LOAD(dy, i);
  if (BATCH_STATS) {
    float r = stat[ch];
    float inv_m = 1.0 / float(pc.count / pc.c);
    float xhat = (LOAD(x, i) - mean[ch]) * r;
    dx[i] = r * g * (d - sum_dy[ch] * inv_m - xhat * sum_dy_xhat[ch] * inv_m);
  } else {
    dx[i] = d * g * inversesqrt(stat[ch] + pc.eps);
  }
}
