#version 450
#extension GL_GOOGLE_include_directive : require
// SGD with momentum (and Nesterov) over one contiguous float range, as torch.optim.SGD:
//   d = g * clip + weight_decay * p
//   buf = first step ? d : momentum * buf + (1 - dampening) * d
//   p -= lr * (NESTEROV ? d + momentum * buf : buf)
// hyper[hyper_base + 0] = lr, [1] = 1 on the first step (the buffer starts as a copy of d), else 0.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const uint NESTEROV = 0;
layout(std430, binding = 0) buffer Param { float p[]; };
layout(std430, binding = 1) readonly buffer Grad { float g[]; };
layout(std430, binding = 2) buffer Momentum { float buf[]; };
layout(std430, binding = 3) readonly buffer Hyper { float hyper[]; };
layout(std430, binding = 4) readonly buffer Clip { float clip[]; };
layout(push_constant) uniform Push { uint count; uint hyper_base; float weight_decay; float momentum; float one_minus_dampening; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  float lr = hyper[pc.hyper_base];
  bool first = hyper[pc.hyper_base + 1] != 0.0;
  float param = p[i];
  float d = g[i] * clip[0] + pc.weight_decay * param;
  float b = first ? d : pc.momentum * buf[i] + pc.one_minus_dampening * d;
  buf[i] = b;
  p[i] = param - lr * (NESTEROV != 0 ? d + pc.momentum * b : b);
}
