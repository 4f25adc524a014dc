#version 450
#extension GL_GOOGLE_include_directive : require
// Convolution backward weight (grad of the weight), GPU profile: implicit GEMM through shared memory, per group
//   partial[z, o, k] = sum_{p in chunk z} DY[o, p] * X[p, k],  p = (n, oh, ow),  k = (c, kh, kw)
// with X[p, k] the input value tap k of output position p reads (0 in the padding). The op sums the chunks.
// Grid: x = tiles of Cg * KH * KW, y = groups * tiles of O / groups, z = chunks of `chunk` output positions.
#include "conv_shape.glsl"
layout(std430, binding = 0) readonly buffer DY { float dy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) writeonly buffer Partial { float partial[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;

uint group_, Og_, Cg_, KK_, p0_;

float load_a(uint o, uint k) {  // DY[o, p0 + k]
  uint P = pc.s.OH * pc.s.OW, p = p0_ + k;
  return o < Og_ ? dy[((p / P) * pc.s.O + group_ * Og_ + o) * P + p % P] : 0.0;
}

float load_b(uint k, uint col) {  // X[p0 + k, col]
  if (col >= Cg_ * KK_) return 0.0;
  uint P = pc.s.OH * pc.s.OW, p = p0_ + k, n = p / P, r = p % P;
  uint c = col / KK_, kh = (col % KK_) / pc.s.KW, kw = col % pc.s.KW;
  int ih = int((r / pc.s.OW) * pc.s.stride_h + kh * pc.s.dilation_h) - pc.s.pad_h;
  int iw = int((r % pc.s.OW) * pc.s.stride_w + kw * pc.s.dilation_w) - pc.s.pad_w;
  if (uint(ih) >= pc.s.H || uint(iw) >= pc.s.W) return 0.0;
  return x[((n * pc.s.C + group_ * Cg_ + c) * pc.s.H + uint(ih)) * pc.s.W + uint(iw)];
}

#define A_K_CONTIGUOUS 1
#define B_K_CONTIGUOUS 1
#include "tiled_gemm.glsl"

void main() {
  Og_ = pc.s.O / pc.s.groups;
  Cg_ = pc.s.C / pc.s.groups;
  KK_ = pc.s.KH * pc.s.KW;
  group_ = gl_WorkGroupID.y / pc.s.channel_tiles;
  p0_ = gl_WorkGroupID.z * pc.s.chunk;
  uint m0 = (gl_WorkGroupID.y % pc.s.channel_tiles) * GEMM_TILE, n0 = gl_WorkGroupID.x * GEMM_TILE;
  float acc[4][4];
  tiled_gemm(m0, n0, min(pc.s.chunk, pc.s.N * pc.s.OH * pc.s.OW - p0_), acc);

  uint t = gl_LocalInvocationIndex, cols = Cg_ * KK_;
  for (int i = 0; i < 4; ++i) {
    uint o = m0 + t / 16 + 16 * i;
    if (o >= Og_) continue;
    for (int j = 0; j < 4; ++j) {
      uint col = n0 + t % 16 + 16 * j;
      if (col < cols) partial[(gl_WorkGroupID.z * pc.s.O + group_ * Og_ + o) * cols + col] = acc[i][j];
    }
  }
}
