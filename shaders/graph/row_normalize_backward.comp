#version 450
#extension GL_GOOGLE_include_directive : require
// The gradient of y = x / max(|x|, eps) per row: (gy - y (y . gy)) / |x| where |x| > eps, gy / eps elsewhere
// (the clamped norm is a constant there). The norm is recomputed from x rather than saved.
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer GradY { float gy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) writeonly buffer GradX { float gx[]; };
layout(push_constant) uniform Push { uint rows; uint cols; float eps; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float sq = 0.0, dot_xg = 0.0;
  for (uint c = 0; c < pc.cols; ++c) {
    float v = x[base + c];
    sq += v * v;
    dot_xg += v * gy[base + c];
  }
  float norm = sqrt(sq);
  bool clamped = norm <= pc.eps;
  float inv = 1.0 / max(norm, pc.eps);
  // y . gy = (x . gy) / |x|, so the projection term is x (x . gy) / |x|^3.
  float proj = clamped ? 0.0 : dot_xg * inv * inv * inv;
  for (uint c = 0; c < pc.cols; ++c) gx[base + c] = gy[base + c] * inv - x[base + c] * proj;
}
