#version 450
#extension GL_GOOGLE_include_directive : require
// SGD without momentum over one contiguous float range of the parameters (PyTorch's torch.optim.SGD):
//   d = g * clip + weight_decay * p;  p -= lr * d
// hyper[hyper_base + 0] = lr (refilled by the host before every run, so schedules need no re-recording).
#include "index.glsl"
layout(local_size_x = 256) in;
layout(std430, binding = 0) buffer Param { float p[]; };
layout(std430, binding = 1) readonly buffer Grad { float g[]; };
layout(std430, binding = 2) readonly buffer Hyper { float hyper[]; };
layout(std430, binding = 3) readonly buffer Clip { float clip[]; };
layout(push_constant) uniform Push { uint count; uint hyper_base; float weight_decay; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  float lr = hyper[pc.hyper_base];
  float param = p[i];
  float d = g[i] * clip[0] + pc.weight_decay * param;
  p[i] = param - lr * d;
}
