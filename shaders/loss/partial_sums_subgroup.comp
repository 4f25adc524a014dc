#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
// Partial sums of scale * loss(pred - target) (LOSS from loss_fn.glsl), one per workgroup of `parts`
// (GPU-profile kernel): a grid-stride loop, then subgroup sums combined in shared memory. Makes no assumption
// about the subgroup size. The host sums the partials in a second dispatch unless there is only one.
#include "index.glsl"
#include "loss_fn.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int LOSS = 0;
layout(std430, binding = 0) readonly buffer Pred { float pred[]; };
layout(std430, binding = 1) readonly buffer Target { float target[]; };
layout(std430, binding = 2) writeonly buffer Partial { float partial[]; };
layout(push_constant) uniform Push { uint count; uint parts; float beta; float scale; } pc;
shared float sub_sums[256];
void main() {
  uint w = linear_workgroup();
  if (w >= pc.parts) return;  // uniform per workgroup
  uint stride = pc.parts * gl_WorkGroupSize.x;
  float acc = 0.0;
  for (uint i = w * gl_WorkGroupSize.x + gl_LocalInvocationID.x; i < pc.count; i += stride)
    acc += loss_value(LOSS, pred[i] - target[i], pc.beta);
  acc = subgroupAdd(acc);
  if (subgroupElect()) sub_sums[gl_SubgroupID] = acc;
  barrier();
  if (gl_LocalInvocationID.x == 0) {
    float total = 0.0;
    for (uint k = 0; k < gl_NumSubgroups; ++k) total += sub_sums[k];
    partial[w] = total * pc.scale;
  }
}
