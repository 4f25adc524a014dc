#version 450
#extension GL_GOOGLE_include_directive : require
// Gradient of sparsemax over rows, from the forward output p: one invocation per row (CPU-profile kernel).
//   dz_i = [p_i > 0] (dp_i - sum_{j: p_j > 0} dp_j / |{j: p_j > 0}|)
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer GradP { float dp[]; };
layout(std430, binding = 1) readonly buffer P { float p[]; };
layout(std430, binding = 2) writeonly buffer GradZ { float dz[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float sum = 0.0, n = 0.0;
  for (uint c = 0; c < pc.cols; ++c) {
    if (p[base + c] > 0.0) {
      sum += dp[base + c];
      n += 1.0;
    }
  }
  float mean = sum / max(n, 1.0);
  for (uint c = 0; c < pc.cols; ++c) dz[base + c] = p[base + c] > 0.0 ? dp[base + c] - mean : 0.0;
}
