#version 450
#extension GL_GOOGLE_include_directive : require
// Layer norm's dgamma = sum over rows of dy * xhat and dbeta = sum over rows of dy: one invocation per column
// (CPU-profile kernel). Neighbouring lanes read neighbouring columns, so the loads are contiguous and the
// per-row mean and rstd are uniform across lanes.
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer X { float x[]; };
layout(std430, binding = 2) readonly buffer Mean { float mean[]; };
layout(std430, binding = 3) readonly buffer Rstd { float rstd[]; };
layout(std430, binding = 4) writeonly buffer GradGamma { float dgamma[]; };
layout(std430, binding = 5) writeonly buffer GradBeta { float dbeta[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
void main() {
  uint c = linear_invocation();
  if (c >= pc.cols) return;
  float gg = 0.0, gb = 0.0;
  for (uint r = 0; r < pc.rows; ++r) {
    uint i = r * pc.cols + c;
    gg += dy[i] * (x[i] - mean[r]) * rstd[r];
    gb += dy[i];
  }
  dgamma[c] = gg;
  dbeta[c] = gb;
}
