#version 450
#extension GL_GOOGLE_include_directive : require
// Convolution forward, GPU profile: implicit GEMM through shared memory, per group g
//   y[n, o, p] = sum_k W[o, k] * X[k, (n, p)],  k = (c, kh, kw) (the weight's own layout), X gathered from x
// with the padding test per element (no im2col buffer). Grid: x (+ z fold) = pixel tiles, y = groups * tiles of O.
#include "activation.glsl"
#include "conv_shape.glsl"
layout(constant_id = 0) const bool HAS_BIAS = false;
layout(constant_id = 1) const int ACT = 0;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) readonly buffer Wt { float w[]; };
layout(std430, binding = 2) readonly buffer Bias { float bias[]; };
layout(std430, binding = 3) writeonly buffer Y { float y[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;

uint group_, Og_, Cg_, KK_;

float load_a(uint m, uint k) {  // W of this group: [Og, Cg * KH * KW]
  return m < Og_ ? w[(group_ * Og_ + m) * Cg_ * KK_ + k] : 0.0;
}

float load_b(uint k, uint col) {  // X: row k = (c, kh, kw), column = output pixel (n, oh, ow)
  uint P = pc.s.OH * pc.s.OW;
  if (col >= pc.s.N * P) return 0.0;
  uint n = col / P, r = col % P, c = k / KK_, kh = (k % KK_) / pc.s.KW, kw = k % pc.s.KW;
  int ih = int((r / pc.s.OW) * pc.s.stride_h + kh * pc.s.dilation_h) - pc.s.pad_h;
  int iw = int((r % pc.s.OW) * pc.s.stride_w + kw * pc.s.dilation_w) - pc.s.pad_w;
  if (uint(ih) >= pc.s.H || uint(iw) >= pc.s.W) return 0.0;
  return x[((n * pc.s.C + group_ * Cg_ + c) * pc.s.H + uint(ih)) * pc.s.W + uint(iw)];
}

#define A_K_CONTIGUOUS 1
#define B_K_CONTIGUOUS 0
#include "tiled_gemm.glsl"

void main() {
  Og_ = pc.s.O / pc.s.groups;
  Cg_ = pc.s.C / pc.s.groups;
  KK_ = pc.s.KH * pc.s.KW;
  group_ = gl_WorkGroupID.y / pc.s.channel_tiles;
  uint m0 = (gl_WorkGroupID.y % pc.s.channel_tiles) * GEMM_TILE;
  uint n0 = (gl_WorkGroupID.x + gl_WorkGroupID.z * gl_NumWorkGroups.x) * GEMM_TILE;
  float acc[4][4];
  tiled_gemm(m0, n0, Cg_ * KK_, acc);

  uint t = gl_LocalInvocationIndex, P = pc.s.OH * pc.s.OW;
  for (int i = 0; i < 4; ++i) {
    uint m = m0 + t / 16 + 16 * i;
    if (m >= Og_) continue;
    uint o = group_ * Og_ + m;
    for (int j = 0; j < 4; ++j) {
      uint col = n0 + t % 16 + 16 * j;
      if (col >= pc.s.N * P) continue;
      float v = acc[i][j] + (HAS_BIAS ? bias[o] : 0.0);
      y[((col / P) * pc.s.O + o) * P + col % P] = activate(ACT, v, pc.s.alpha);
    }
  }
}
