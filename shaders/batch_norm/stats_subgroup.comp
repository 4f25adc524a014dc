#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Batch statistics of an NCHW input, one workgroup per channel (GPU-profile kernel): writes the mean and
// 1/sqrt(var + eps) (biased variance) for the normalization and the backward, and updates the running
// statistics in place as PyTorch does, running = (1 - momentum) running + momentum batch, with the unbiased
// variance. Sums are taken relative to the channel's first element (shifted data) against the cancellation of
// sum(x^2) - n mean^2 in a single pass.
#include "index.glsl"
#include "workgroup_sum.glsl"
layout(local_size_x_id = 0) in;  // at most 256 (see row_workgroup_size in op_support.h)
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) buffer RunningMean { float running_mean[]; };
layout(std430, binding = 2) buffer RunningVar { float running_var[]; };
layout(std430, binding = 3) writeonly buffer Mean { float mean[]; };
layout(std430, binding = 4) writeonly buffer Rstd { float rstd[]; };
layout(push_constant) uniform Push { uint n; uint c; uint hw; float eps; float momentum; } pc;
void main() {
  uint ch = linear_workgroup();
  if (ch >= pc.c) return;  // uniform per workgroup
  uint total = pc.n * pc.hw;
  float shift = x[ch * pc.hw];
  vec2 acc = vec2(0.0);
  for (uint j = gl_LocalInvocationID.x; j < total; j += gl_WorkGroupSize.x) {
    uint b = j / pc.hw;
    float d = x[(b * pc.c + ch) * pc.hw + (j - b * pc.hw)] - shift;
    acc += vec2(d, d * d);
  }
  acc = workgroup_sum(acc);
  if (gl_LocalInvocationID.x == 0) {
    float count = float(total);
    float mean_d = acc.x / count;
    float var = max(acc.y / count - mean_d * mean_d, 0.0);
    float mu = shift + mean_d;
    mean[ch] = mu;
    rstd[ch] = inversesqrt(var + pc.eps);
    running_mean[ch] = (1.0 - pc.momentum) * running_mean[ch] + pc.momentum * mu;
    running_var[ch] = (1.0 - pc.momentum) * running_var[ch] + pc.momentum * var * (count / (count - 1.0));
  }
}
