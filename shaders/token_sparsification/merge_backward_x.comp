#version 450
#extension GL_GOOGLE_include_directive : require
// The gradient of merge.comp's y with respect to x (the direct path): gy on unkept rows; on kept rows 0
// (GATE 0) or (1 - sigmoid(score[r])) gy (GATE 1).
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const uint GATE = 0u;
layout(std430, binding = 0) readonly buffer GY { float gy[]; };
layout(std430, binding = 1) readonly buffer Scores { float scores[]; };
layout(std430, binding = 2) readonly buffer Inverse { int inverse[]; };
layout(std430, binding = 3) writeonly buffer GX { float gx[]; };
layout(push_constant) uniform Push { uint rows; uint c; } pc;
void main() {
  uint o = linear_invocation();
  if (o >= pc.rows * pc.c) return;
  uint r = o / pc.c;
  float g = gy[o];
  float kept = 0.0;
  if (GATE == 1u) kept = g * (1.0 - 1.0 / (1.0 + exp(-scores[r])));
  gx[o] = inverse[r] >= 0 ? kept : g;
}
