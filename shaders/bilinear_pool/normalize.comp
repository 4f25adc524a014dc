#version 450
#extension GL_GOOGLE_include_directive : require
// out = f(scale z) / max(|f(scale z)|, 1e-12) per row (without L2: f(scale z)); `sum_sq` holds each row's |y|^2.
#include "signed_sqrt.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool SIGNED_SQRT = true;
layout(constant_id = 1) const bool L2 = true;
layout(std430, binding = 0) readonly buffer Z { float z[]; };
layout(std430, binding = 1) readonly buffer SumSq { float sum_sq[]; };  // z again (never read) without L2
layout(std430, binding = 2) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint cols; float scale; float eps; } pc;
void main() {
  uint row = gl_WorkGroupID.y, col = gl_GlobalInvocationID.x;  // a 2-D grid: no index is divided
  if (col >= pc.cols) return;
  uint i = row * pc.cols + col;
  float f = pooled_value(SIGNED_SQRT, pc.scale * z[i], pc.eps);
  y[i] = L2 ? f * inverse_norm(sum_sq[row]) : f;
}
