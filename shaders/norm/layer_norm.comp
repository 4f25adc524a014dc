#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "norm/layer_norm_texels" (cmake/shaders.cmake).
// Layer norm over rows of length `cols`: one invocation per row (CPU-profile kernel). Also writes each row's
// mean and 1/sqrt(var + eps) for the backward. The variance is accumulated relative to the row's first element
// (shifted data), which avoids the cancellation of sum(x^2) - n mean^2 with one pass instead of two.
// Without HAS_GAMMA / HAS_BETA the gamma / beta bindings hold a placeholder that is never read.
#include "index.glsl"
#include "operands.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool HAS_BETA = false;
FLOAT_INPUT(0, X, x);
FLOAT_INPUT(1, Gamma, gamma);
FLOAT_INPUT(2, Beta, beta);
layout(std430, binding = 3) writeonly buffer Y { float y[]; };
layout(std430, binding = 4) writeonly buffer Mean { float mean[]; };
layout(std430, binding = 5) writeonly buffer Rstd { float rstd[]; };
layout(push_constant) uniform Push { uint rows; uint cols; float eps; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float shift = LOAD(x, base);
  float s = 0.0, sq = 0.0;
  for (uint c = 0; c < pc.cols; ++c) {
    float d = LOAD(x, base + c) - shift;
    s += d;
    sq += d * d;
  }
  float n = float(pc.cols);
  float mean_d = s / n;
  float mu = shift + mean_d;
  float r = inversesqrt(max(sq / n - mean_d * mean_d, 0.0) + pc.eps);
  for (uint c = 0; c < pc.cols; ++c) {
    float v = (LOAD(x, base + c) - mu) * r;
    if (HAS_GAMMA) v *= LOAD(gamma, c);
    if (HAS_BETA) v += LOAD(beta, c);
    y[base + c] = v;
  }
  mean[row] = mu;
  rstd[row] = r;
}
