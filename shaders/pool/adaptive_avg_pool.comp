#version 450
#extension GL_GOOGLE_include_directive : require
// Adaptive average pooling over NCHW, one invocation per output element.
#include "index.glsl"
#include "adaptive.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) writeonly buffer Y { float y[]; };
void main() {
  uint o = linear_invocation();
  if (o >= pc.planes * pc.out_h * pc.out_w) return;
  uint ow = o % pc.out_w, oh = (o / pc.out_w) % pc.out_h, plane = o / (pc.out_w * pc.out_h);
  uvec2 rows = adaptive_window(oh, pc.in_h, pc.out_h), cols = adaptive_window(ow, pc.in_w, pc.out_w);
  uint base = plane * pc.in_h * pc.in_w;
  float acc = 0.0;
  for (uint ih = rows.x; ih < rows.y; ++ih)
    for (uint iw = cols.x; iw < cols.y; ++iw) acc += x[base + ih * pc.in_w + iw];
  y[o] = acc / float((rows.y - rows.x) * (cols.y - cols.x));
}
