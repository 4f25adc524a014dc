#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of softmax (LOG: log-softmax) over rows, from the forward output y: one invocation per row
// (CPU-profile kernel).
//   softmax:     dx = y * (dy - sum(dy * y))
//   log-softmax: dx = dy - exp(y) * sum(dy)
#include "index.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool LOG = false;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer Y { float y[]; };
layout(std430, binding = 2) writeonly buffer GradX { float dx[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float dot = 0.0;
  for (uint c = 0; c < pc.cols; ++c) dot += LOG ? dy[base + c] : dy[base + c] * y[base + c];
  for (uint c = 0; c < pc.cols; ++c) {
    uint i = base + c;
    dx[i] = LOG ? dy[i] - exp(y[i]) * dot : y[i] * (dy[i] - dot);
  }
}
