#version 450
#extension GL_GOOGLE_include_directive : require
// Adadelta over one contiguous float range, as torch.optim.Adadelta:
//   g = grad * clip + wd * p
//   sq = rho * sq + (1 - rho) * g^2
//   delta = sqrt(acc + eps) / sqrt(sq + eps) * g
//   acc = rho * acc + (1 - rho) * delta^2
//   p -= lr * delta
// hyper[hyper_base + 0] = lr.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) buffer Param { float p[]; };
layout(std430, binding = 1) readonly buffer Grad { float g[]; };
layout(std430, binding = 2) buffer SquareAvg { float sq[]; };
layout(std430, binding = 3) buffer AccDelta { float acc[]; };
layout(std430, binding = 4) readonly buffer Hyper { float hyper[]; };
layout(std430, binding = 5) readonly buffer Clip { float clip[]; };
layout(push_constant) uniform Push { uint count; uint hyper_base; float weight_decay; float rho; float eps; float one_minus_rho; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  float lr = hyper[pc.hyper_base];
  float param = p[i];
  float grad = g[i] * clip[0] + pc.weight_decay * param;
  float s = pc.rho * sq[i] + pc.one_minus_rho * grad * grad;
  float a = acc[i];
  float delta = sqrt(a + pc.eps) / sqrt(s + pc.eps) * grad;
  sq[i] = s;
  acc[i] = pc.rho * a + pc.one_minus_rho * delta * delta;
  p[i] = param - lr * delta;
}
