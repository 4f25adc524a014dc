#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of correlation with respect to a, one invocation per element of a: it gathers, in ascending k,
// gy at the same pixel times b at the pixel displaced by channel k (in-image taps only). Deterministic, no atomics.
#include "index.glsl"
#include "correlation.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer GradOut { float gy[]; };
layout(std430, binding = 1) readonly buffer B { float b[]; };
layout(std430, binding = 2) writeonly buffer GradA { float ga[]; };
void main() {
  uint e = linear_invocation();
  uint plane = pc.height * pc.width;
  if (e >= pc.items * pc.channels * plane) return;
  ivec2 p = ivec2(e % pc.width, (e / pc.width) % pc.height);
  uint n = e / (plane * pc.channels), channel_base = e - uint(p.y) * pc.width - uint(p.x);
  uint g_base = n * taps() * plane + uint(p.y) * pc.width + uint(p.x);
  float acc = 0.0;
  for (uint k = 0; k < taps(); ++k) {
    ivec2 q = p + displacement_of(k);
    if (inside(q)) acc += gy[g_base + k * plane] * b[channel_base + uint(q.y) * pc.width + uint(q.x)];
  }
  ga[e] = acc / float(pc.channels);
}
