#version 450
#extension GL_GOOGLE_include_directive : require
// Partial sums of scale * loss(pred - target) (LOSS from loss_fn.glsl): invocation t of `parts` sums the
// elements t, t + parts, ... (CPU-profile kernel: neighbouring lanes read neighbouring elements). The host
// sums the partials in a second dispatch unless there is only one.
#include "index.glsl"
#include "loss_fn.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const int LOSS = 0;
layout(std430, binding = 0) readonly buffer Pred { float pred[]; };
layout(std430, binding = 1) readonly buffer Target { float target[]; };
layout(std430, binding = 2) writeonly buffer Partial { float partial[]; };
layout(push_constant) uniform Push { uint count; uint parts; float beta; float scale; } pc;
void main() {
  uint t = linear_invocation();
  if (t >= pc.parts) return;
  float acc = 0.0;
  for (uint i = t; i < pc.count; i += pc.parts) acc += loss_value(LOSS, pred[i] - target[i], pc.beta);
  partial[t] = acc * pc.scale;
}
