#version 450
#extension GL_GOOGLE_include_directive : require
// Max pooling over NCHW, one invocation per output element. Also writes the argmax (the input's index within
// its H x W plane) for the backward: the first maximum in row-major window order, and NaN wins, as PyTorch.
#include "index.glsl"
#include "window.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) writeonly buffer Y { float y[]; };
layout(std430, binding = 2) writeonly buffer Argmax { int argmax[]; };
void main() {
  uint o = linear_invocation();
  if (o >= pc.planes * pc.out_h * pc.out_w) return;
  uint ow = o % pc.out_w, oh = (o / pc.out_w) % pc.out_h, plane = o / (pc.out_w * pc.out_h);
  int h0 = int(oh * pc.stride_h) - int(pc.pad_h), w0 = int(ow * pc.stride_w) - int(pc.pad_w);
  uint base = plane * pc.in_h * pc.in_w;
  float best = uintBitsToFloat(0xff800000u);  // -inf
  int best_at = -1;
  for (uint kh = 0; kh < pc.kernel_h; ++kh) {
    int ih = h0 + int(kh * pc.dilation_h);
    if (ih < 0 || ih >= int(pc.in_h)) continue;
    for (uint kw = 0; kw < pc.kernel_w; ++kw) {
      int iw = w0 + int(kw * pc.dilation_w);
      if (iw < 0 || iw >= int(pc.in_w)) continue;
      int at = ih * int(pc.in_w) + iw;
      float v = x[base + uint(at)];
      if (best_at < 0 || v > best || isnan(v)) {
        best = v;
        best_at = at;
      }
    }
  }
  y[o] = best;
  argmax[o] = best_at;
}
