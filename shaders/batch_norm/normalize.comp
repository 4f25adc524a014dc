#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// texel variant: built again with OPERAND_TEXELS=1 as "batch_norm/normalize_texels" (cmake/shaders.cmake).
// y = (x - mean[c]) * inv[c] * gamma[c] + beta[c] over an NCHW input, one invocation per element, then with
// HAS_RESIDUAL plus a residual of x's shape and with RELU max(y, 0) (a residual block's BN, skip sum and ReLU in
// one pass). inv is the batch's 1/sqrt(var + eps) as the statistics kernel wrote it, or with RUNNING_STATS
// computed here from the running variance. Bindings of absent inputs hold a placeholder that is never read.
#include "operands.glsl"
#include "index.glsl"
#include "block8.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool HAS_BETA = false;
layout(constant_id = 2) const bool RUNNING_STATS = false;
layout(constant_id = 3) const bool HAS_RESIDUAL = false;
layout(constant_id = 4) const bool RELU = false;
layout(constant_id = 5) const bool BLOCK8 = false;  // CPU: 8 elements per invocation (block8.glsl)
FLOAT_INPUT(0, X, x);
FLOAT_INPUT(1, Gamma, gamma);
FLOAT_INPUT(2, Beta, beta);
FLOAT_INPUT(3, Mean, mean);
FLOAT_INPUT(4, Stat, stat);  // rstd, or running_var with RUNNING_STATS
layout(std430, binding = 5) writeonly buffer Y { float y[]; };
layout(std430, binding = 5) writeonly buffer Y8 { u64vec4 y8[]; };
FLOAT_INPUT(6, Residual, residual);
layout(push_constant) uniform Push { uint count; uint c; uint hw; float eps; } pc;
float value(uint i) {
  uint ch = (i / pc.hw) % pc.c;
  float inv = RUNNING_STATS ? inversesqrt(LOAD(stat, ch) + pc.eps) : LOAD(stat, ch);
  float v = (LOAD(x, i) - LOAD(mean, ch)) * inv;
  if (HAS_GAMMA) v *= LOAD(gamma, ch);
  if (HAS_BETA) v += LOAD(beta, ch);
  if (HAS_RESIDUAL) v += LOAD(residual, i);
  return RELU ? max(v, 0.0) : v;
}
void main() {
  uint i = linear_invocation();
  if (BLOCK8) {
    i = block8_index(i, pc.count);
    float v[8];
    [[unroll]] for (uint e = 0; e < 8; ++e) v[e] = value(8 * i + e);
    y8[i] = pack8(v);
    return;
  }
  if (i < pc.count) y[i] = value(i);
}
