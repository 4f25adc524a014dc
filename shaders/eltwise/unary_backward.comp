#version 450
#extension GL_GOOGLE_include_directive : require
// grad_x = grad_y * act'(x, y).
#include "index.glsl"
#include "activation.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int ACT = 0;
layout(std430, binding = 0) readonly buffer GradY { float gy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Y { float y[]; };
layout(std430, binding = 3) writeonly buffer GradX { float gx[]; };
layout(push_constant) uniform Push { uint count; float alpha; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  gx[i] = gy[i] * activate_derivative(ACT, x[i], y[i], pc.alpha);
}
