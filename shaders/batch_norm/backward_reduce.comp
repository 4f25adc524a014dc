#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "batch_norm/backward_reduce_texels" (cmake/shaders.cmake).
// Per-channel sums of the batch norm backward, one invocation per channel over N, H and W (CPU-profile
// kernel): dgamma = sum of dy * xhat, dbeta = sum of dy, with xhat = (x - mean) * inv. inv is the batch's rstd,
// or with RUNNING_STATS 1/sqrt(running_var + eps). With RELU_MASK dy is the gradient of relu(y): it counts only
// where the forward's output y was positive. Summed per image first so that long channels lose less to rounding.
#include "operands.glsl"
#include "index.glsl"
layout(local_size_x = 8) in;  // channels are few: one SIMD chunk per workgroup spreads them over the cores
layout(constant_id = 0) const bool RUNNING_STATS = false;
layout(constant_id = 1) const bool RELU_MASK = false;
FLOAT_INPUT(0, GradY, dy);
FLOAT_INPUT(1, X, x);
layout(std430, binding = 2) readonly buffer Mean { float mean[]; };
layout(std430, binding = 3) readonly buffer Stat { float stat[]; };
layout(std430, binding = 4) writeonly buffer GradGamma { float dgamma[]; };
layout(std430, binding = 5) writeonly buffer GradBeta { float dbeta[]; };
FLOAT_INPUT(6, Y, y);  // with RELU_MASK, else a placeholder
layout(push_constant) uniform Push { uint n; uint c; uint hw; float eps; } pc;
void main() {
  uint ch = linear_invocation();
  if (ch >= pc.c) return;
  float mu = mean[ch];
  float inv = RUNNING_STATS ? inversesqrt(stat[ch] + pc.eps) : stat[ch];
  vec2 acc = vec2(0.0);
  for (uint b = 0; b < pc.n; ++b) {
    uint base = (b * pc.c + ch) * pc.hw;
    vec2 image = vec2(0.0);
    for (uint i = 0; i < pc.hw; ++i) {
      float d = RELU_MASK && LOAD(y, base + i) <= 0.0 ? 0.0 : LOAD(dy, base + i);
      image += vec2(d * (LOAD(x, base + i) - mu), d);
    }
    acc += image;
  }
  dgamma[ch] = acc.x * inv;
  dbeta[ch] = acc.y;
}
