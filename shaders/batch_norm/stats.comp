#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "batch_norm/stats_texels" (cmake/shaders.cmake).
// Batch statistics of an NCHW input, one invocation per channel over N, H and W (CPU-profile kernel): writes
// the mean and 1/sqrt(var + eps) (biased variance) for the normalization and the backward, and updates the
// running statistics in place as PyTorch does, running = (1 - momentum) running + momentum batch, with the
// unbiased variance. Sums are taken relative to the channel's first element (shifted data) against the
// cancellation of sum(x^2) - n mean^2, and per image first so that long channels lose less to rounding.
#include "operands.glsl"
#include "index.glsl"
layout(local_size_x = 8) in;  // channels are few: one SIMD chunk per workgroup spreads them over the cores
FLOAT_INPUT(0, X, x);
layout(std430, binding = 1) buffer RunningMean { float running_mean[]; };
layout(std430, binding = 2) buffer RunningVar { float running_var[]; };
layout(std430, binding = 3) writeonly buffer Mean { float mean[]; };
layout(std430, binding = 4) writeonly buffer Rstd { float rstd[]; };
layout(push_constant) uniform Push { uint n; uint c; uint hw; float eps; float momentum; } pc;
void main() {
  uint ch = linear_invocation();
  if (ch >= pc.c) return;
  float shift = LOAD(x, ch * pc.hw);
  vec2 acc = vec2(0.0);
  for (uint b = 0; b < pc.n; ++b) {
    uint base = (b * pc.c + ch) * pc.hw;
    vec2 image = vec2(0.0);
    for (uint i = 0; i < pc.hw; ++i) {
      float d = LOAD(x, base + i) - shift;
      image += vec2(d, d * d);
    }
    acc += image;
  }
  float count = float(pc.n * pc.hw);
  float mean_d = acc.x / count;
  float var = max(acc.y / count - mean_d * mean_d, 0.0);
  float mu = shift + mean_d;
  mean[ch] = mu;
  rstd[ch] = inversesqrt(var + pc.eps);
  running_mean[ch] = (1.0 - pc.momentum) * running_mean[ch] + pc.momentum * mu;
  running_var[ch] = (1.0 - pc.momentum) * running_var[ch] + pc.momentum * var * (count / (count - 1.0));
}
