#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "norm/affine_grad_texels" (cmake/shaders.cmake).
// Layer norm's dgamma = sum over rows of dy * xhat and dbeta = sum over rows of dy: one invocation per column
// (CPU-profile kernel). Neighbouring lanes read neighbouring columns, so the loads are contiguous and the
// per-row mean and rstd are uniform across lanes.
#include "index.glsl"
#include "operands.glsl"
layout(local_size_x = 64) in;
FLOAT_INPUT(0, GradY, dy);
FLOAT_INPUT(1, X, x);
FLOAT_INPUT(2, Mean, mean);
FLOAT_INPUT(3, Rstd, rstd);
layout(std430, binding = 4) writeonly buffer GradGamma { float dgamma[]; };
layout(std430, binding = 5) writeonly buffer GradBeta { float dbeta[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint c = linear_invocation();
  if (c >= pc.cols) return;
  float gg = 0.0, gb = 0.0;
  for (uint r = 0; r < pc.rows; ++r) {
    uint i = r * pc.cols + c;
    gg += LOAD(dy, i) * (LOAD(x, i) - LOAD(mean, r)) * LOAD(rstd, r);
    gb += LOAD(dy, i);
  }
  dgamma[c] = gg;
  dbeta[c] = gb;
}
