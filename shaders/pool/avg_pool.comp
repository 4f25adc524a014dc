#version 450
#extension GL_GOOGLE_include_directive : require
// Average pooling over NCHW, one invocation per output element; the divisor follows PyTorch (see avg_window).
#include "index.glsl"
#include "window.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool COUNT_INCLUDE_PAD = true;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) writeonly buffer Y { float y[]; };
void main() {
  uint o = linear_invocation();
  if (o >= pc.planes * pc.out_h * pc.out_w) return;
  uint ow = o % pc.out_w, oh = (o / pc.out_w) % pc.out_h, plane = o / (pc.out_w * pc.out_h);
  AvgWindow win = avg_window(oh, ow, COUNT_INCLUDE_PAD);
  uint base = plane * pc.in_h * pc.in_w;
  float acc = 0.0;
  for (int ih = win.begin.x; ih < win.end.x; ++ih)
    for (int iw = win.begin.y; iw < win.end.y; ++iw) acc += x[base + uint(ih) * pc.in_w + uint(iw)];
  y[o] = acc / win.divisor;
}
