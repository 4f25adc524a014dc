#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Per-channel sums of the batch norm backward, one workgroup per channel (GPU-profile kernel):
// dgamma = sum of dy * xhat, dbeta = sum of dy, with xhat = (x - mean) * inv. inv is the batch's rstd, or with
// RUNNING_STATS 1/sqrt(running_var + eps). With RELU_MASK dy is the gradient of relu(y): it counts only where the
// forward's output y was positive.
#include "index.glsl"
#include "workgroup_sum.glsl"
layout(local_size_x_id = 1) in;  // at most 256 (see row_workgroup_size in op_support.h)
layout(constant_id = 0) const bool RUNNING_STATS = false;
layout(constant_id = 2) const bool RELU_MASK = false;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Mean { float mean[]; };
layout(std430, binding = 3) readonly buffer Stat { float stat[]; };
layout(std430, binding = 4) writeonly buffer GradGamma { float dgamma[]; };
layout(std430, binding = 5) writeonly buffer GradBeta { float dbeta[]; };
layout(std430, binding = 6) readonly buffer Y { float y[]; };  // with RELU_MASK, else a placeholder
layout(push_constant) uniform Push { uint n; uint c; uint hw; float eps; } pc;
void main() {
  uint ch = linear_workgroup();
  if (ch >= pc.c) return;  // uniform per workgroup
  uint total = pc.n * pc.hw;
  float mu = mean[ch];
  vec2 acc = vec2(0.0);
  for (uint j = gl_LocalInvocationID.x; j < total; j += gl_WorkGroupSize.x) {
    uint b = j / pc.hw;
    uint k = (b * pc.c + ch) * pc.hw + (j - b * pc.hw);
    float d = RELU_MASK && y[k] <= 0.0 ? 0.0 : dy[k];
    acc += vec2(d * (x[k] - mu), d);
  }
  acc = workgroup_sum(acc);
  if (gl_LocalInvocationID.x == 0) {
    float inv = RUNNING_STATS ? inversesqrt(stat[ch] + pc.eps) : stat[ch];
    dgamma[ch] = acc.x * inv;
    dbeta[ch] = acc.y;
  }
}
