#version 450
#extension GL_GOOGLE_include_directive : require
// gx[a, i, k] = sum over j with index[j] == i of gy[a, j, k]: each input position gathers the gradient rows that
// selected it, in ascending j, so the result is bitwise deterministic (no atomics, no order-dependent sums).
// Costs m index reads per input element; out-of-range indices match no position and are dropped.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer GradY { float gy[]; };
layout(std430, binding = 1) readonly buffer Index { int index[]; };
layout(std430, binding = 2) writeonly buffer GradX { float gx[]; };
layout(push_constant) uniform Push { uint outer; uint n; uint m; uint inner; } pc;
void main() {
  uint o = linear_invocation();
  if (o >= pc.outer * pc.n * pc.inner) return;
  uint k = o % pc.inner;
  int i = int((o / pc.inner) % pc.n);
  uint a = o / (pc.inner * pc.n);
  uint row = a * pc.m * pc.inner + k;
  float acc = 0.0;
  for (uint j = 0; j < pc.m; ++j)
    if (index[j] == i) acc += gy[row + j * pc.inner];
  gx[o] = acc;
}
