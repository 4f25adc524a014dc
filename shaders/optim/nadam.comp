#version 450
#extension GL_GOOGLE_include_directive : require
// NAdam over one contiguous float range, as torch.optim.NAdam (momentum decay psi, mu_t = beta1 (1 - 0.5 *
// 0.96^(t psi))); DECOUPLED = 1 is its decoupled_weight_decay:
//   g = grad * clip;  decoupled: p *= 1 - lr * wd;  else g += wd * p
//   m = lerp(m, g, 1 - beta1);  v = beta2 * v + (1 - beta2) * g^2;  denom = sqrt(v / bc2) + eps
//   p -= lr (1 - mu_t) / (1 - prod_{i<=t} mu_i) * g / denom + lr mu_{t+1} / (1 - prod_{i<=t+1} mu_i) * m / denom
// The host computes the mu products in double: hyper[hyper_base + 0] = lr, [1] = 1 - beta2^t,
// [2] = the coefficient of g, [3] = the coefficient of m, [4] = 1 - lr * wd.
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
  float bc2 = hyper[pc.hyper_base + 1];
  float grad_coef = hyper[pc.hyper_base + 2];
  float avg_coef = hyper[pc.hyper_base + 3];
  float param = p[i];
  float grad = g[i] * clip[0];
  if (DECOUPLED != 0) param *= hyper[pc.hyper_base + 4];
  else grad += pc.weight_decay * param;
  float mi = m[i];
  mi += (grad - mi) * pc.one_minus_beta1;
  float vi = pc.beta2 * v[i] + pc.one_minus_beta2 * grad * grad;
  m[i] = mi;
  v[i] = vi;
  float denom = sqrt(vi / bc2) + pc.eps;
  p[i] = param - (grad_coef * grad + avg_coef * mi) / denom;
}
