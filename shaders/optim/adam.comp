#version 450
#extension GL_GOOGLE_include_directive : require
// Adam, or AdamW with DECOUPLED = 1, over one contiguous float range, as torch.optim.Adam / AdamW:
//   g = grad * clip;  AdamW: p *= 1 - lr * wd;  Adam: g += wd * p
//   m = lerp(m, g, 1 - beta1);  v = beta2 * v + (1 - beta2) * g^2
//   p -= (lr / bc1) * m / (sqrt(v) / sqrt(bc2) + eps)
// The step-dependent factors come from the host, computed in double like PyTorch's Python scalars:
// hyper[hyper_base + 0] = lr, [1] = lr / (1 - beta1^t), [2] = sqrt(1 - beta2^t), [3] = 1 - lr * wd.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const uint DECOUPLED = 0;
layout(std430, binding = 0) buffer Param { float p[]; };
layout(std430, binding = 1) readonly buffer Grad { float g[]; };
layout(std430, binding = 2) buffer ExpAvg { float m[]; };
layout(std430, binding = 3) buffer ExpAvgSq { float v[]; };
layout(std430, binding = 4) readonly buffer Hyper { float hyper[]; };
layout(std430, binding = 5) readonly buffer Clip { float clip[]; };
layout(push_constant) uniform Push { uint count; uint hyper_base; float weight_decay; float beta1; float beta2; float eps;
  float one_minus_beta1; float one_minus_beta2; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  float step_size = hyper[pc.hyper_base + 1];
  float bc2_sqrt = hyper[pc.hyper_base + 2];
  float param = p[i];
  float grad = g[i] * clip[0];
  if (DECOUPLED != 0) param *= hyper[pc.hyper_base + 3];
  else grad += pc.weight_decay * param;
  float mi = m[i];
  mi += (grad - mi) * pc.one_minus_beta1;
  float vi = pc.beta2 * v[i] + pc.one_minus_beta2 * grad * grad;
  m[i] = mi;
  v[i] = vi;
  p[i] = param - step_size * mi / (sqrt(vi) / bc2_sqrt + pc.eps);
}
