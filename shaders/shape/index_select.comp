#version 450
#extension GL_GOOGLE_include_directive : require
// y[a, j, k] = x[a, index[j], k] over x viewed as [outer, n, inner] and y as [outer, m, inner].
// An index outside [0, n) yields 0 (never a clamped row): reading past the axis would be silent garbage.
// Raw 32-bit words are copied, so x may be f32 or integer.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer X { uint x[]; };
layout(std430, binding = 1) readonly buffer Index { int index[]; };
layout(std430, binding = 2) writeonly buffer Y { uint y[]; };
layout(push_constant) uniform Push { uint outer; uint n; uint m; uint inner; } pc;
void main() {
  uint o = linear_invocation();
  if (o >= pc.outer * pc.m * pc.inner) return;
  uint k = o % pc.inner;
  uint j = (o / pc.inner) % pc.m;
  uint a = o / (pc.inner * pc.m);
  int idx = index[j];
  y[o] = idx >= 0 && uint(idx) < pc.n ? x[(a * pc.n + uint(idx)) * pc.inner + k] : 0u;
}
