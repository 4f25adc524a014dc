#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of layer norm with respect to x: one invocation per row (CPU-profile kernel). With g = dy * gamma
// and xhat = (x - mean) * rstd:  dx = rstd * (g - mean(g) - xhat * mean(g * xhat)).
// Without HAS_GAMMA the gamma binding holds a placeholder that is never read.
#include "index.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 3) readonly buffer Mean { float mean[]; };
layout(std430, binding = 4) readonly buffer Rstd { float rstd[]; };
layout(std430, binding = 5) writeonly buffer GradX { float dx[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float mu = mean[row], r = rstd[row];
  float sum_g = 0.0, sum_gx = 0.0;
  for (uint c = 0; c < pc.cols; ++c) {
    float g = HAS_GAMMA ? dy[base + c] * gamma[c] : dy[base + c];
    sum_g += g;
    sum_gx += g * (x[base + c] - mu) * r;
  }
  float mean_g = sum_g / float(pc.cols), mean_gx = sum_gx / float(pc.cols);
  for (uint c = 0; c < pc.cols; ++c) {
    float g = HAS_GAMMA ? dy[base + c] * gamma[c] : dy[base + c];
    float xhat = (x[base + c] - mu) * r;
    dx[base + c] = r * (g - mean_g - xhat * mean_gx);
  }
}
