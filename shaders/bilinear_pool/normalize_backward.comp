#version 450
#extension GL_GOOGLE_include_directive : require
// d loss / d z of out = f(scale z) / n, n = max(|f|, 1e-12):
//   scale f'(scale z) (grad_out - out (out . grad_out)) / n = scale f' (grad_out / n - f dot / n^3),
// dot = f . grad_out per row (row_partial.comp); where the norm is clamped, n is a constant (no dot term).
#include "signed_sqrt.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const bool SIGNED_SQRT = true;
layout(constant_id = 1) const bool L2 = true;
layout(std430, binding = 0) readonly buffer GradOut { float go[]; };
layout(std430, binding = 1) readonly buffer Z { float z[]; };
layout(std430, binding = 2) readonly buffer SumSq { float sum_sq[]; };  // z again (never read) without L2
layout(std430, binding = 3) readonly buffer Dot { float dot_fg[]; };    // z again (never read) without L2
layout(std430, binding = 4) writeonly buffer GradZ { float gz[]; };
layout(push_constant) uniform Push { uint cols; float scale; float eps; } pc;
void main() {
  uint row = gl_WorkGroupID.y, col = gl_GlobalInvocationID.x;  // a 2-D grid: no index is divided
  if (col >= pc.cols) return;
  uint i = row * pc.cols + col;
  float u = pc.scale * z[i];
  float g = go[i];
  if (L2) {
    float s = sum_sq[row];
    float inv = inverse_norm(s);
    float proj = sqrt(s) > 1e-12 ? pooled_value(SIGNED_SQRT, u, pc.eps) * dot_fg[row] * inv * inv * inv : 0.0;
    g = g * inv - proj;
  }
  gz[i] = pc.scale * pooled_derivative(SIGNED_SQRT, u, pc.eps) * g;
}
