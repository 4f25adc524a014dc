#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
// Adam, or AdamW with DECOUPLED = 1, over one contiguous float range, as torch.optim.Adam / AdamW:
//   g = grad * clip;  AdamW: p *= 1 - lr * wd;  Adam: g += wd * p
//   m = lerp(m, g, 1 - beta1);  v = beta2 * v + (1 - beta2) * g^2
//   p -= (lr / bc1) * m / (sqrt(v) / sqrt(bc2) + eps)
// The step-dependent factors come from the host, computed in double like PyTorch's Python scalars:
// hyper[hyper_base + 0] = lr, [1] = lr / (1 - beta1^t), [2] = sqrt(1 - beta2^t), [3] = 1 - lr * wd.
#include "index.glsl"
#include "block8.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const uint DECOUPLED = 0;
// CPU devices: 8 floats per invocation, loaded and stored as blocks (block8.glsl); count is then a multiple of 8
// (the host binds the chunk's last block whole: the parameter store pads entries to blocks, with zeros that stay
// zeros). Spare invocations return instead of redoing a block: the update is in place.
layout(constant_id = 1) const bool BLOCK8 = false;
layout(std430, binding = 0) buffer Param { float p[]; };
layout(std430, binding = 1) readonly buffer Grad { float g[]; };
layout(std430, binding = 2) buffer ExpAvg { float m[]; };
layout(std430, binding = 3) buffer ExpAvgSq { float v[]; };
layout(std430, binding = 4) readonly buffer Hyper { float hyper[]; };
layout(std430, binding = 5) readonly buffer Clip { float clip[]; };
layout(std430, binding = 0) buffer Param8 { u64vec4 p8[]; };
layout(std430, binding = 1) readonly buffer Grad8 { u64vec4 g8[]; };
layout(std430, binding = 2) buffer ExpAvg8 { u64vec4 m8[]; };
layout(std430, binding = 3) buffer ExpAvgSq8 { u64vec4 v8[]; };
layout(push_constant) uniform Push { uint count; uint hyper_base; float weight_decay; float beta1; float beta2; float eps;
  float one_minus_beta1; float one_minus_beta2; } pc;

// One element's update: param, mi and vi in place.
void update(inout float param, float grad, inout float mi, inout float vi, float step_size, float bc2_sqrt,
            float decay, float factor) {
  grad *= factor;
  if (DECOUPLED != 0) param *= decay;
  else grad += pc.weight_decay * param;
  mi += (grad - mi) * pc.one_minus_beta1;
  vi = pc.beta2 * vi + pc.one_minus_beta2 * grad * grad;
  param = param - step_size * mi / (sqrt(vi) / bc2_sqrt + pc.eps);
}

void main() {
  uint i = linear_invocation();
  if (BLOCK8 ? i >= pc.count / 8 : i >= pc.count) return;
  float step_size = hyper[pc.hyper_base + 1];
  float bc2_sqrt = hyper[pc.hyper_base + 2];
  float decay = hyper[pc.hyper_base + 3];
  float factor = clip[0];
  if (BLOCK8) {
    u64vec4 pw = p8[i], gw = g8[i], mw = m8[i], vw = v8[i];
    float pv[8], mv[8], vv[8];
    [[unroll]] for (uint e = 0; e < 8; ++e) {
      pv[e] = unpack8(pw, e);
      mv[e] = unpack8(mw, e);
      vv[e] = unpack8(vw, e);
      update(pv[e], unpack8(gw, e), mv[e], vv[e], step_size, bc2_sqrt, decay, factor);
    }
    m8[i] = pack8(mv);
    v8[i] = pack8(vv);
    p8[i] = pack8(pv);
    return;
  }
  float param = p[i], mi = m[i], vi = v[i];
  update(param, g[i], mi, vi, step_size, bc2_sqrt, decay, factor);
  m[i] = mi;
  v[i] = vi;
  p[i] = param;
}
