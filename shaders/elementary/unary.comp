#version 450
#extension GL_GOOGLE_include_directive : require
// y = f(x) for the elementary functions of layers/ops/elementary.h (FN: 0 sqrt(x + eps), 1 acos(clamp(x)))
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int FN = 0;
layout(std430, binding = 0) readonly buffer In { float x[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint count; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  if (FN == 0) y[i] = sqrt(max(x[i] + pc.eps, 0.0));
  else y[i] = acos(clamp(x[i], -1.0 + pc.eps, 1.0 - pc.eps));
}
