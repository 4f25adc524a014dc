#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Gradient of layer norm with respect to x: one workgroup per row (GPU-profile kernel). With g = dy * gamma
// and xhat = (x - mean) * rstd:  dx = rstd * (g - mean(g) - xhat * mean(g * xhat)).
// Without HAS_GAMMA the gamma binding holds a placeholder that is never read.
#include "index.glsl"
#include "workgroup_sum.glsl"
layout(local_size_x_id = 1) in;  // at most 256 (see row_workgroup_size in norm.cpp)
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 3) readonly buffer Mean { float mean[]; };
layout(std430, binding = 4) readonly buffer Rstd { float rstd[]; };
layout(std430, binding = 5) writeonly buffer GradX { float dx[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_workgroup();
  if (row >= pc.rows) return;  // uniform per workgroup
  uint base = row * pc.cols;
  float mu = mean[row], r = rstd[row];
  vec2 acc = vec2(0.0);
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x) {
    float g = HAS_GAMMA ? dy[base + c] * gamma[c] : dy[base + c];
    acc += vec2(g, g * (x[base + c] - mu) * r);
  }
  acc = workgroup_sum(acc) / float(pc.cols);
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x) {
    float g = HAS_GAMMA ? dy[base + c] * gamma[c] : dy[base + c];
    float xhat = (x[base + c] - mu) * r;
    dx[base + c] = r * (g - acc.x - xhat * acc.y);
  }
}
