#version 450
#extension GL_GOOGLE_include_directive : require
// a = max(s, 0) + eps: cosine similarities with negatives clamped and every entry lifted by eps.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer S { float s[]; };
layout(std430, binding = 1) writeonly buffer A { float a[]; };
layout(push_constant) uniform Push { uint count; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  a[i] = max(s[i], 0.0) + pc.eps;
}
