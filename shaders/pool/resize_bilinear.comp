#version 450
#extension GL_GOOGLE_include_directive : require
// Bilinear resize over NCHW, one invocation per output element, with PyTorch's order of operations.
#include "index.glsl"
#include "resize.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 3) writeonly buffer Y { float y[]; };
void main() {
  uint o = linear_invocation();
  if (o >= pc.planes * pc.out_h * pc.out_w) return;
  uint ow = o % pc.out_w, oh = (o / pc.out_w) % pc.out_h, plane = o / (pc.out_w * pc.out_h);
  uint base = plane * pc.in_h * pc.in_w;
  uint r0 = base + row_lo(oh) * pc.in_w, r1 = base + row_hi(oh) * pc.in_w;
  uint c0 = col_lo(ow), c1 = col_hi(ow);
  float fh = row_frac(oh), fw = col_frac(ow);
  y[o] = (1.0 - fh) * ((1.0 - fw) * x[r0 + c0] + fw * x[r0 + c1]) + fh * ((1.0 - fw) * x[r1 + c0] + fw * x[r1 + c1]);
}
