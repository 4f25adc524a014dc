#version 450
#extension GL_GOOGLE_include_directive : require
// Empties the depth keys (all ones: no triangle, infinitely far) and zeroes the large-triangle counters. The key
// buffer is padded to whole workgroups of uvec4 so the stores need no bounds check.
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) writeonly buffer Keys { uvec4 keys[]; };
layout(std430, binding = 1) writeonly buffer Counters { uint counters[]; };
layout(push_constant) uniform Push { uint counter_words; } pc;
void main() {
  uint i = linear_invocation();
  keys[i] = uvec4(0xffffffffu);
  if (i < pc.counter_words) counters[i] = 0u;
}
