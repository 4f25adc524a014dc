#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of the mean loss with respect to pred (scale = 1/n) or target (scale = -1/n):
// grad[i] = scale * dloss * loss'(pred[i] - target[i]), where dloss is the scalar loss's gradient.
#include "index.glsl"
#include "loss_fn.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int LOSS = 0;
layout(std430, binding = 0) readonly buffer Pred { float pred[]; };
layout(std430, binding = 1) readonly buffer Target { float target[]; };
layout(std430, binding = 2) readonly buffer GradLoss { float dloss[]; };
layout(std430, binding = 3) writeonly buffer Grad { float grad[]; };
layout(push_constant) uniform Push { uint count; float beta; float scale; } pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  grad[i] = pc.scale * dloss[0] * loss_derivative(LOSS, pred[i] - target[i], pc.beta);
}
