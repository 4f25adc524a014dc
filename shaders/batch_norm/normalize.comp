#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "batch_norm/normalize_texels" (cmake/shaders.cmake).
// y = (x - mean[c]) * inv[c] * gamma[c] + beta[c] over an NCHW input, one invocation per element, then with
// HAS_RESIDUAL plus a residual of x's shape and with RELU max(y, 0) (a residual block's BN, skip sum and ReLU in
// one pass). inv is the batch's 1/sqrt(var + eps) as the statistics kernel wrote it, or with RUNNING_STATS
// computed here from the running variance. Bindings of absent inputs hold a placeholder that is never read.
#include "operands.glsl"
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool HAS_BETA = false;
layout(constant_id = 2) const bool RUNNING_STATS = false;
layout(constant_id = 3) const bool HAS_RESIDUAL = false;
layout(constant_id = 4) const bool RELU = false;
FLOAT_INPUT(0, X, x);
layout(std430, binding = 1) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 2) readonly buffer Beta { float beta[]; };
layout(std430, binding = 3) readonly buffer Mean { float mean[]; };
layout(std430, binding = 4) readonly buffer Stat { float stat[]; };  // rstd, or running_var with RUNNING_STATS
layout(std430, binding = 5) writeonly buffer Y { float y[]; };
FLOAT_INPUT(6, Residual, residual);
layout(push_constant) uniform Push { uint count; uint c; uint hw; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint ch = (i / pc.hw) % pc.c;
  float inv = RUNNING_STATS ? inversesqrt(stat[ch] + pc.eps) : stat[ch];
  float v = (LOAD(x, i) - mean[ch]) * inv;
  if (HAS_GAMMA) v *= gamma[ch];
  if (HAS_BETA) v += beta[ch];
  if (HAS_RESIDUAL) v += LOAD(residual, i);
  y[i] = RELU ? max(v, 0.0) : v;
}
