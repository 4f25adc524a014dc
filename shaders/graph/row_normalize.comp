#version 450
#extension GL_GOOGLE_include_directive : require
// y_i = x_i / max(|x_i|, eps) for every row of length `cols` (the node features of cosine_adjacency): one
// invocation per row.
#include "index.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer X { float x[]; };
layout(std430, binding = 1) writeonly buffer Y { float y[]; };
layout(push_constant) uniform Push { uint rows; uint cols; float eps; } pc;
void main() {
  uint row = linear_invocation();
  if (row >= pc.rows) return;
  uint base = row * pc.cols;
  float sq = 0.0;
  for (uint c = 0; c < pc.cols; ++c) sq += x[base + c] * x[base + c];
  float inv = 1.0 / max(sqrt(sq), pc.eps);
  for (uint c = 0; c < pc.cols; ++c) y[base + c] = x[base + c] * inv;
}
