#version 450
#extension GL_GOOGLE_include_directive : require
// out[i] = value for every element (gradient seeds, zeroing).
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint count; float value; } pc;
void main() {
  uint i = linear_invocation();
  if (i < pc.count) y[i] = pc.value;
}
