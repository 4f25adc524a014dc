#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Gradient of softmax (LOG: log-softmax) over rows, from the forward output y: one workgroup per row,
// the row's dot product from subgroup sums combined in shared memory (GPU-profile kernel). Makes no
// assumption about the subgroup size.
//   softmax:     dx = y * (dy - sum(dy * y))
//   log-softmax: dx = dy - exp(y) * sum(dy)
#include "index.glsl"
layout(local_size_x_id = 1) in;  // at most 256 (see row_workgroup_size in softmax.cpp)
layout(constant_id = 0) const bool LOG = false;
layout(std430, binding = 0) readonly buffer GradY { float dy[]; };
layout(std430, binding = 1) readonly buffer Y { float y[]; };
layout(std430, binding = 2) writeonly buffer GradX { float dx[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
shared float partial[256];
void main() {
  uint row = linear_workgroup();
  if (row >= pc.rows) return;  // uniform per workgroup
  uint base = row * pc.cols;
  float acc = 0.0;
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x)
    acc += LOG ? dy[base + c] : dy[base + c] * y[base + c];
  acc = subgroupAdd(acc);
  if (subgroupElect()) partial[gl_SubgroupID] = acc;
  barrier();
  float dot = 0.0;
  for (uint k = 0; k < gl_NumSubgroups; ++k) dot += partial[k];
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x) {
    uint i = base + c;
    dx[i] = LOG ? dy[i] - exp(y[i]) * dot : y[i] * (dy[i] - dot);
  }
}
