#version 450
#extension GL_GOOGLE_include_directive : require
// A convolution's NCHW tensor with the batch laid along the columns, for GEMMs whose reduction runs over every
// image's positions (the 1x1 weight gradient): z [N, O, P] (P = OH OW) as zc [O, Q] with
//   zc[o, q] = q < N P ? z[n, o, p] : 0,  q = n P + p,
// Q a multiple of 8 (the CPU GEMM's block loads). One invocation per element of zc.
#include "index.glsl"
#include "conv_shape.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Src { float z[]; };
layout(std430, binding = 1) writeonly buffer Dst { float zc[]; };
layout(push_constant) uniform Push {
  ConvShape s;
  uint Q;
} pc;

void main() {
  uint i = linear_invocation();
  uint P = pc.s.OH * pc.s.OW, O = pc.s.O;
  if (i >= O * pc.Q) return;
  uint o = i / pc.Q, q = i % pc.Q, n = q / P, p = q % P;
  zc[i] = q < pc.s.N * P ? z[(n * O + o) * P + p] : 0.0;
}
