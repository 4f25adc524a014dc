#version 450
#extension GL_GOOGLE_include_directive : require
// Softmax (LOG: log-softmax) over rows of length `cols`: one invocation per row (CPU-profile kernel: lavapipe
// runs lanes as SIMD and barriers are slow there). The row max and the sum of exponentials relative to it come
// from one online pass, so a row is read twice rather than three times.
#include "index.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool LOG = false;
layout(std430, binding = 0) readonly buffer In { float x[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float m = x[base];
  float s = 1.0;
  for (uint c = 1; c < pc.cols; ++c) {
    float v = x[base + c];
    if (v > m) {
      s = s * exp(m - v) + 1.0;
      m = v;
    } else {
      s += exp(v - m);
    }
  }
  if (LOG) {
    float log_s = log(s);
    for (uint c = 0; c < pc.cols; ++c) y[base + c] = (x[base + c] - m) - log_s;
  } else {
    float inv_s = 1.0 / s;
    for (uint c = 0; c < pc.cols; ++c) y[base + c] = exp(x[base + c] - m) * inv_s;
  }
}
