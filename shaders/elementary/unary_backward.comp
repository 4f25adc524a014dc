#version 450
#extension GL_GOOGLE_include_directive : require
// grad_x = grad_y * f'(x) for layers/ops/elementary.h: sqrt: 1 / (2 y); acos: -1 / sqrt(1 - x^2) inside the clamp,
// 0 where the clamp holds x (the clamp's own derivative).
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int FN = 0;
layout(std430, binding = 0) readonly buffer GradY { float gy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Y { float y[]; };
layout(std430, binding = 3) writeonly buffer GradX { float gx[]; };
layout(push_constant) uniform Push { uint count; float eps; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  if (FN == 0) {
    gx[i] = y[i] > 0.0 ? gy[i] * 0.5 / y[i] : 0.0;
  } else {
    float v = x[i];
    bool inside = v > -1.0 + pc.eps && v < 1.0 - pc.eps;
    gx[i] = inside ? -gy[i] / sqrt(1.0 - v * v) : 0.0;
  }
}
