#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "norm/layer_norm_backward_texels" (cmake/shaders.cmake).
// Gradient of layer norm with respect to x: one invocation per row (CPU-profile kernel). With g = dy * gamma
// and xhat = (x - mean) * rstd:  dx = rstd * (g - mean(g) - xhat * mean(g * xhat)).
// Without HAS_GAMMA the gamma binding holds a placeholder that is never read.
#include "index.glsl"
#include "operands.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
FLOAT_INPUT(0, GradY, dy);
FLOAT_INPUT(1, X, x);
FLOAT_INPUT(2, Gamma, gamma);
FLOAT_INPUT(3, Mean, mean);
FLOAT_INPUT(4, Rstd, rstd);
layout(std430, binding = 5) writeonly buffer GradX { float dx[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float mu = LOAD(mean, row), r = LOAD(rstd, row);
  float sum_g = 0.0, sum_gx = 0.0;
  for (uint c = 0; c < pc.cols; ++c) {
    float g = HAS_GAMMA ? LOAD(dy, base + c) * LOAD(gamma, c) : LOAD(dy, base + c);
    sum_g += g;
    sum_gx += g * (LOAD(x, base + c) - mu) * r;
  }
  float mean_g = sum_g / float(pc.cols), mean_gx = sum_gx / float(pc.cols);
  for (uint c = 0; c < pc.cols; ++c) {
    float g = HAS_GAMMA ? LOAD(dy, base + c) * LOAD(gamma, c) : LOAD(dy, base + c);
    float xhat = (LOAD(x, base + c) - mu) * r;
    dx[base + c] = r * (g - mean_g - xhat * mean_gx);
  }
}
