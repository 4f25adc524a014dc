#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of correlation with respect to b, one invocation per element of b: it gathers, in ascending k, gy
// times a at the pixel that channel k's displacement brings onto this one (the pixel minus the displacement, when
// in the image). Deterministic, no atomics.
#include "index.glsl"
#include "correlation.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer GradOut { float gy[]; };
layout(std430, binding = 1) readonly buffer A { float a[]; };
layout(std430, binding = 2) writeonly buffer GradB { float gb[]; };
void main() {
  uint e = linear_invocation();
  uint plane = pc.height * pc.width;
  if (e >= pc.items * pc.channels * plane) return;
  ivec2 q = ivec2(e % pc.width, (e / pc.width) % pc.height);
  uint n = e / (plane * pc.channels), channel_base = e - uint(q.y) * pc.width - uint(q.x);
  float acc = 0.0;
  for (uint k = 0; k < taps(); ++k) {
    ivec2 p = q - displacement_of(k);
    if (!inside(p)) continue;
    uint pixel = uint(p.y) * pc.width + uint(p.x);
    acc += gy[(n * taps() + k) * plane + pixel] * a[channel_base + pixel];
  }
  gb[e] = acc / float(pc.channels);
}
