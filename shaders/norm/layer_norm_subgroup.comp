#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Layer norm over rows of length `cols`: one workgroup per row (GPU-profile kernel). Also writes each row's
// mean and 1/sqrt(var + eps) for the backward. Sums are taken relative to the row's first element (shifted
// data) to avoid the cancellation of sum(x^2) - n mean^2 in a single pass.
// Without HAS_GAMMA / HAS_BETA the gamma / beta bindings hold a placeholder that is never read.
#include "index.glsl"
#include "workgroup_sum.glsl"
layout(local_size_x_id = 2) in;  // at most 256 (see row_workgroup_size in norm.cpp)
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool HAS_BETA = false;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 2) readonly buffer Beta { float beta[]; };
layout(std430, binding = 3) writeonly buffer Y { float y[]; };
layout(std430, binding = 4) writeonly buffer Mean { float mean[]; };
layout(std430, binding = 5) writeonly buffer Rstd { float rstd[]; };
layout(push_constant) uniform Push { uint rows; uint cols; float eps; } pc;
void main() {
  uint row = linear_workgroup();
  if (row >= pc.rows) return;  // uniform per workgroup
  uint base = row * pc.cols;
  float shift = x[base];
  vec2 acc = vec2(0.0);
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x) {
    float d = x[base + c] - shift;
    acc += vec2(d, d * d);
  }
  acc = workgroup_sum(acc);
  float n = float(pc.cols);
  float mean_d = acc.x / n;
  float mu = shift + mean_d;
  float r = inversesqrt(max(acc.y / n - mean_d * mean_d, 0.0) + pc.eps);
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x) {
    float v = (x[base + c] - mu) * r;
    if (HAS_GAMMA) v *= gamma[c];
    if (HAS_BETA) v += beta[c];
    y[base + c] = v;
  }
  if (gl_LocalInvocationID.x == 0) {
    mean[row] = mu;
    rstd[row] = r;
  }
}
