#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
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
#include "block8.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool BATCH_STATS = false;
layout(constant_id = 2) const bool RELU_MASK = false;
layout(constant_id = 3) const bool BLOCK8 = false;  // CPU: 8 elements per invocation (block8.glsl)
FLOAT_INPUT(0, GradY, dy);
FLOAT_INPUT(1, X, x);
FLOAT_INPUT(2, Gamma, gamma);
FLOAT_INPUT(3, Mean, mean);
FLOAT_INPUT(4, Stat, stat);  // rstd with BATCH_STATS, else running_var
FLOAT_INPUT(5, SumGradXhat, sum_dy_xhat);
FLOAT_INPUT(6, SumGrad, sum_dy);
layout(std430, binding = 7) writeonly buffer GradX { float dx[]; };
layout(std430, binding = 7) writeonly buffer GradX8 { u64vec4 dx8[]; };
FLOAT_INPUT(8, Y, y);
layout(push_constant) uniform Push { uint count; uint c; uint hw; float eps; } pc;
float value(uint i) {
  uint ch = (i / pc.hw) % pc.c;
  float g = HAS_GAMMA ? LOAD(gamma, ch) : 1.0;
  float d = RELU_MASK && LOAD(y, i) <= 0.0 ? 0.0 : LOAD(dy, i);
  if (!BATCH_STATS) return d * g * inversesqrt(LOAD(stat, ch) + pc.eps);
  float r = LOAD(stat, ch);
  float inv_m = 1.0 / float(pc.count / pc.c);
  float xhat = (LOAD(x, i) - LOAD(mean, ch)) * r;
  return r * g * (d - LOAD(sum_dy, ch) * inv_m - xhat * LOAD(sum_dy_xhat, ch) * inv_m);
}
void main() {
  uint i = linear_invocation();
  if (BLOCK8) {
    i = block8_index(i, pc.count);
    float v[8];
    [[unroll]] for (uint e = 0; e < 8; ++e) v[e] = value(8 * i + e);
    dx8[i] = pack8(v);
    return;
  }
  if (i < pc.count) dx[i] = value(i);
}
