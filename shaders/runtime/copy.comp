#version 450
#extension GL_GOOGLE_include_directive : require
// out = in, same element count (a gradient that must land in its parameter's slot).
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) readonly buffer In { float x[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint count; } pc;
void main() {
  uint i = linear_invocation();
  if (i < pc.count) y[i] = x[i];
}
