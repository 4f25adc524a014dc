#version 450
#extension GL_GOOGLE_include_directive : require
// The gradient of merge.comp's y with respect to the updated rows u [M, C]: gu[j] = gy[index[j]] (GATE 0) or
// sigmoid(score[index[j]]) gy[index[j]] (GATE 1).
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const uint GATE = 0u;
layout(std430, binding = 0) readonly buffer GY { float gy[]; };
layout(std430, binding = 1) readonly buffer Scores { float scores[]; };
layout(std430, binding = 2) readonly buffer Index { int index[]; };
layout(std430, binding = 3) writeonly buffer GU { float gu[]; };
layout(push_constant) uniform Push { uint m; uint c; } pc;
void main() {
  uint o = linear_invocation();
  if (o >= pc.m * pc.c) return;
  uint j = o / pc.c, col = o % pc.c;
  uint r = uint(index[j]);
  float g = gy[r * pc.c + col];
  if (GATE == 1u) g *= 1.0 / (1.0 + exp(-scores[r]));
  gu[o] = g;
}
