#version 450
#extension GL_GOOGLE_include_directive : require
// out = a + b, same shapes: sums the gradient contributions that reach one tensor.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) readonly buffer B { float b[]; };
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint count; } pc;
void main() {
  uint i = linear_invocation();
  if (i < pc.count) y[i] = a[i] + b[i];
}
