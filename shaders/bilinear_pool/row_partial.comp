#version 450
#extension GL_GOOGLE_include_directive : require
// Per-chunk partial sums over rows of z [rows, cols] for the L2 norm of bilinear pooling: one invocation per
// (row, chunk of `chunk` columns), so long rows (C D = 262144 for C = 512) spread over many lanes and no loop runs
// past lavapipe's 65,535 iterations. With f = pooled_value(scale z):
//   !WITH_GRAD: partial = sum f^2              (the forward's |y|^2)
//    WITH_GRAD: partial = sum f * grad_out     (the backward's y . grad_out)
#include "index.glsl"
#include "signed_sqrt.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool SIGNED_SQRT = true;
layout(constant_id = 1) const bool WITH_GRAD = false;
layout(std430, binding = 0) readonly buffer Z { float z[]; };
layout(std430, binding = 1) readonly buffer GradOut { float go[]; };  // z again (never read) without WITH_GRAD
layout(std430, binding = 2) writeonly buffer Partial { float partial[]; };
layout(push_constant) uniform Push { uint rows; uint cols; uint chunks; uint chunk; float scale; float eps; } pc;
void main() {
  uint idx = linear_invocation();
  if (idx >= pc.rows * pc.chunks) return;
  uint row = idx / pc.chunks, c = idx - row * pc.chunks;
  uint begin = c * pc.chunk, end = min(pc.cols, begin + pc.chunk);
  uint base = row * pc.cols;
  float acc = 0.0;
  for (uint j = begin; j < end; ++j) {
    float f = pooled_value(SIGNED_SQRT, pc.scale * z[base + j], pc.eps);
    acc += WITH_GRAD ? f * go[base + j] : f * f;
  }
  partial[idx] = acc;
}
