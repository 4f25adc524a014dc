#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Softmax (LOG: log-softmax) over rows of length `cols`: one workgroup per row (GPU-profile kernel). Each
// invocation keeps an online (max, sum of exp relative to max) pair over its strided elements; pairs are
// merged within subgroups, then across subgroups through shared memory. Makes no assumption about the
// subgroup size.
#include "index.glsl"
layout(local_size_x_id = 1) in;  // at most 256 (see row_workgroup_size in softmax.cpp)
layout(constant_id = 0) const bool LOG = false;
layout(std430, binding = 0) readonly buffer In { float x[]; };
layout(std430, binding = 1) writeonly buffer Out { float y[]; };
layout(push_constant) uniform Push { uint rows; uint cols; } pc;
shared float part_max[256];
shared float part_sum[256];
// Finite, so that merging an invocation that saw no element never computes inf - inf.
const float kLowest = -3.402823466e38;
void main() {
  uint row = linear_workgroup();
  if (row >= pc.rows) return;  // uniform per workgroup
  uint base = row * pc.cols;
  float m = kLowest;
  float s = 0.0;
  for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x) {
    float v = x[base + c];
    if (v > m) {
      s = s * exp(m - v) + 1.0;
      m = v;
    } else {
      s += exp(v - m);
    }
  }
  float sub_max = subgroupMax(m);
  float sub_sum = subgroupAdd(s * exp(m - sub_max));
  if (subgroupElect()) {
    part_max[gl_SubgroupID] = sub_max;
    part_sum[gl_SubgroupID] = sub_sum;
  }
  barrier();
  float row_max = part_max[0];
  for (uint k = 1; k < gl_NumSubgroups; ++k) row_max = max(row_max, part_max[k]);
  float row_sum = 0.0;
  for (uint k = 0; k < gl_NumSubgroups; ++k) row_sum += part_sum[k] * exp(part_max[k] - row_max);
  if (LOG) {
    float log_s = log(row_sum);
    for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x)
      y[base + c] = (x[base + c] - row_max) - log_s;
  } else {
    float inv_s = 1.0 / row_sum;
    for (uint c = gl_LocalInvocationID.x; c < pc.cols; c += gl_WorkGroupSize.x)
      y[base + c] = exp(x[base + c] - row_max) * inv_s;
  }
}
