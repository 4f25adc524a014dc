#version 450
#extension GL_GOOGLE_include_directive : require
// Sums render/render_backward*.comp's per-pixel contributions per item, first over chunks of pixels: one workgroup
// per (chunk, item) walks the chunk's three contributions per pixel in a fixed order, keeps those of its item's slot
// and adds all 16 partials at once (one read of the slots for all of them); render/render_grad_finish.comp sums the
// chunks in order. No atomics: the gradient is the same replay after replay.
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const uint CHUNK = 4096;  // pixels per workgroup

layout(std430, binding = 0) readonly buffer Partials { float partials[]; };  // [images, 3, 16, H, W]
layout(std430, binding = 1) readonly buffer Slots { int slots[]; };          // [images, 3, H, W]
layout(std430, binding = 2) writeonly buffer ChunkSums { float chunk_sums[]; };  // [B, chunks, 16]

shared float lane_sums[16][64];

void main() {
  uint hw = pc.width * pc.height;
  uint chunk = gl_WorkGroupID.x, chunks = gl_NumWorkGroups.x, item = gl_WorkGroupID.y;
  uint lane = gl_LocalInvocationID.x;
  uint image = item / pc.items_per_image;
  int slot = int(item - image * pc.items_per_image);
  float sums[16];
  for (uint j = 0u; j < 16u; ++j) sums[j] = 0.0;
  uint begin = chunk * CHUNK, end = min(begin + CHUNK, hw);
  for (uint kind = 0u; kind < 3u; ++kind) {
    uint slot_base = (image * 3u + kind) * hw, base = (image * 3u + kind) * 16u * hw;
    for (uint p = begin + lane; p < end; p += 64u)
      if (slots[slot_base + p] == slot)
        for (uint j = 0u; j < 16u; ++j) sums[j] += partials[base + j * hw + p];
  }
  for (uint j = 0u; j < 16u; ++j) lane_sums[j][lane] = sums[j];
  barrier();
  for (uint half_size = 32u; half_size > 0u; half_size >>= 1u) {
    if (lane < half_size)
      for (uint j = 0u; j < 16u; ++j) lane_sums[j][lane] += lane_sums[j][lane + half_size];
    barrier();
  }
  if (lane < 16u) chunk_sums[(item * chunks + chunk) * 16u + lane] = lane_sums[lane][0];
}
