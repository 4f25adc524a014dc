#version 450
#extension GL_GOOGLE_include_directive : require
// Convolution backward data (grad of the input), GPU profile: implicit GEMM through shared memory, per group
//   dx[n, c, i] = sum_k W[c, k] * DY[k, (n, i)],  k = (o, kh, kw),  i = (ih, iw)
// where DY[k, (n, i)] = dy[n, o, oh, ow] for the output position (oh, ow) tap (kh, kw) reads input i from, and
// 0 where that position is off the stride grid or outside the output. Grid: x (+ z fold) = input-pixel tiles,
// y = groups * tiles of C / groups.
#include "conv_shape.glsl"
layout(std430, binding = 0) readonly buffer DY { float dy[]; };
layout(std430, binding = 1) readonly buffer Wt { float w[]; };
layout(std430, binding = 2) writeonly buffer DX { float dx[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;

uint group_, Og_, Cg_, KK_;

float load_a(uint c, uint k) {  // W[c, (o, tap)] = w[g * Og + o, c, tap]
  return c < Cg_ ? w[((group_ * Og_ + k / KK_) * Cg_ + c) * KK_ + k % KK_] : 0.0;
}

float load_b(uint k, uint col) {
  uint HW = pc.s.H * pc.s.W;
  if (col >= pc.s.N * HW) return 0.0;
  uint n = col / HW, i = col % HW, o = k / KK_, kh = (k % KK_) / pc.s.KW, kw = k % pc.s.KW;
  int th = int(i / pc.s.W) + pc.s.pad_h - int(kh * pc.s.dilation_h);
  int tw = int(i % pc.s.W) + pc.s.pad_w - int(kw * pc.s.dilation_w);
  if (th < 0 || tw < 0 || uint(th) % pc.s.stride_h != 0 || uint(tw) % pc.s.stride_w != 0) return 0.0;
  uint oh = uint(th) / pc.s.stride_h, ow = uint(tw) / pc.s.stride_w;
  if (oh >= pc.s.OH || ow >= pc.s.OW) return 0.0;
  return dy[((n * pc.s.O + group_ * Og_ + o) * pc.s.OH + oh) * pc.s.OW + ow];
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
  tiled_gemm(m0, n0, Og_ * KK_, acc);

  uint t = gl_LocalInvocationIndex, HW = pc.s.H * pc.s.W;
  for (int i = 0; i < 4; ++i) {
    uint c = m0 + t / 16 + 16 * i;
    if (c >= Cg_) continue;
    for (int j = 0; j < 4; ++j) {
      uint col = n0 + t % 16 + 16 * j;
      if (col < pc.s.N * HW) dx[((col / HW) * pc.s.C + group_ * Cg_ + c) * HW + col % HW] = acc[i][j];
    }
  }
}
