// The body of batch_norm/normalize and batch_norm/normalize_texels (OPERAND_TEXELS 1: x, residual read through
// R32F texel buffers, which lavapipe fetches far faster than storage-buffer loads in a loop).
#ifndef OPERAND_TEXELS
#error "define OPERAND_TEXELS (0 or 1) before including normalize.glsl"
#endif
// y = (x - mean[c]) * inv[c] * gamma[c] + beta[c] over an NCHW input, one invocation per element, then with
// HAS_RESIDUAL plus a residual of x's shape and with RELU max(y, 0) (a residual block's BN, skip sum and ReLU in
// one pass). inv is the batch's 1/sqrt(var + eps) as the statistics kernel wrote it, or with RUNNING_STATS
// computed here from the running variance. Bindings of absent inputs hold a placeholder that is never read.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool HAS_GAMMA = false;
layout(constant_id = 1) const bool HAS_BETA = false;
layout(constant_id = 2) const bool RUNNING_STATS = false;
layout(constant_id = 3) const bool HAS_RESIDUAL = false;
layout(constant_id = 4) const bool RELU = false;
#if OPERAND_TEXELS
layout(binding = 0) uniform samplerBuffer x_texels;
#define x_at(i) texelFetch(x_texels, int(i)).r
#else
layout(std430, binding = 0) readonly buffer X { float x[]; };
#define x_at(i) x[i]
#endif
layout(std430, binding = 1) readonly buffer Gamma { float gamma[]; };
layout(std430, binding = 2) readonly buffer Beta { float beta[]; };
layout(std430, binding = 3) readonly buffer Mean { float mean[]; };
layout(std430, binding = 4) readonly buffer Stat { float stat[]; };  // rstd, or running_var with RUNNING_STATS
layout(std430, binding = 5) writeonly buffer Y { float y[]; };
#if OPERAND_TEXELS
layout(binding = 6) uniform samplerBuffer residual_texels;
#define residual_at(i) texelFetch(residual_texels, int(i)).r
#else
layout(std430, binding = 6) readonly buffer Residual { float residual[]; };
#define residual_at(i) residual[i]
#endif
layout(push_constant) uniform Push { uint count; uint c; uint hw; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint ch = (i / pc.hw) % pc.c;
  float inv = RUNNING_STATS ? inversesqrt(stat[ch] + pc.eps) : stat[ch];
  float v = (x_at(i) - mean[ch]) * inv;
  if (HAS_GAMMA) v *= gamma[ch];
  if (HAS_BETA) v += beta[ch];
  if (HAS_RESIDUAL) v += residual_at(i);
  y[i] = RELU ? max(v, 0.0) : v;
}
