#version 450
#extension GL_GOOGLE_include_directive : require
// Sums render/render_backward.comp's per-pixel contributions into each item's gradient: one workgroup per
// (partial, item) walks its image's three contributions per pixel in a fixed order and keeps those of its slot.
// Partials 0..11 are the pose's [R | t]; 12..15 those of K', turned into the full image's intrinsics through the
// crop's scale (fx' = fx W / width, cx' = (cx - x0 + 1/2) W / width - 1/2).
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_CROP = false;

layout(std430, binding = 0) readonly buffer Partials { float partials[]; };  // [images, 3, 16, H, W]
layout(std430, binding = 1) readonly buffer Slots { int slots[]; };          // [images, 3, H, W]
layout(std430, binding = 2) readonly buffer Crops { vec4 crops[]; };         // [B, 4]
layout(std430, binding = 3) writeonly buffer PoseGrad { float pose_grad[]; };    // [B, 3, 4]
layout(std430, binding = 4) writeonly buffer IntrinsicsGrad { float k_grad[]; };  // [B, 4]

shared float partial_sums[64];

void main() {
  uint hw = pc.width * pc.height;
  uint j = gl_WorkGroupID.x, item = gl_WorkGroupID.y, lane = gl_LocalInvocationID.x;
  uint image = item / pc.items_per_image;
  int slot = int(item - image * pc.items_per_image);
  float sum = 0.0;
  for (uint kind = 0u; kind < 3u; ++kind) {
    uint slot_base = (image * 3u + kind) * hw, base = ((image * 3u + kind) * 16u + j) * hw;
    for (uint p = lane; p < hw; p += 64u)
      if (slots[slot_base + p] == slot) sum += partials[base + p];
  }
  partial_sums[lane] = sum;
  barrier();
  for (uint half_size = 32u; half_size > 0u; half_size >>= 1u) {
    if (lane < half_size) partial_sums[lane] += partial_sums[lane + half_size];
    barrier();
  }
  if (lane != 0u) return;
  float total = partial_sums[0];
  if (j < 12u) {
    pose_grad[12u * item + j] = total;
  } else {
    float scale = 1.0;
    if (HAS_CROP) scale = (j == 12u || j == 14u) ? float(pc.width) / crops[item].z : float(pc.height) / crops[item].w;
    k_grad[4u * item + (j - 12u)] = total * scale;
  }
}
