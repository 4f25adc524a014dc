#version 450
#extension GL_GOOGLE_include_directive : require
// Correlation forward, one invocation per output element: the channel mean of a at the pixel times b at the
// displaced pixel, 0 where that falls outside the image.
#include "index.glsl"
#include "correlation.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) readonly buffer B { float b[]; };
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
void main() {
  uint o = linear_invocation();
  uint plane = pc.height * pc.width;
  if (o >= pc.items * taps() * plane) return;
  ivec2 p = ivec2(o % pc.width, (o / pc.width) % pc.height);
  uint k = (o / plane) % taps(), n = o / (plane * taps());
  ivec2 q = p + displacement_of(k);
  float acc = 0.0;
  if (inside(q)) {
    uint at = n * pc.channels * plane + uint(p.y) * pc.width + uint(p.x);
    uint bt = n * pc.channels * plane + uint(q.y) * pc.width + uint(q.x);
    for (uint c = 0; c < pc.channels; ++c) acc += a[at + c * plane] * b[bt + c * plane];
  }
  y[o] = acc / float(pc.channels);
}
