#version 450
#extension GL_GOOGLE_include_directive : require
// The weight of the stride-1 backward data pass, which is the forward convolution of dy with it:
//   wt[g * Cg + c, o, kh, kw] = w[g * Og + o, c, KH - 1 - kh, KW - 1 - kw]   (per group: swap O and C, flip taps).
#include "index.glsl"
#include "conv_shape.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Wt { float w[]; };
layout(std430, binding = 1) writeonly buffer Flipped { float wt[]; };
layout(push_constant) uniform Push { ConvShape s; } pc;
void main() {
  uint i = linear_invocation();
  uint Cg = pc.s.C / pc.s.groups, Og = pc.s.O / pc.s.groups, KK = pc.s.KH * pc.s.KW;
  if (i >= pc.s.O * Cg * KK) return;
  uint tap = i % KK, o = (i / KK) % Og, cc = i / (KK * Og);  // cc = g * Cg + c
  uint g = cc / Cg, c = cc % Cg;
  wt[i] = w[((g * Og + o) * Cg + c) * KK + (KK - 1 - tap)];
}
