#version 450
#extension GL_GOOGLE_include_directive : require
// One invocation per (item, partial): the chunks of render/render_grad_sum.comp summed in order. Partials 0..11 are
// the pose's [R | t]; 12..15 those of K', turned into the full image's intrinsics through the crop's scale
// (fx' = fx W / width, cx' = (cx - x0 + 1/2) W / width - 1/2).
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_CROP = false;
layout(constant_id = 1) const uint CHUNKS = 1;

layout(std430, binding = 0) readonly buffer ChunkSums { float chunk_sums[]; };  // [B, chunks, 16]
layout(std430, binding = 1) readonly buffer Crops { vec4 crops[]; };            // [B, 4]
layout(std430, binding = 2) writeonly buffer PoseGrad { float pose_grad[]; };    // [B, 3, 4]
layout(std430, binding = 3) writeonly buffer IntrinsicsGrad { float k_grad[]; };  // [B, 4]

void main() {
  uint index = gl_GlobalInvocationID.x;
  if (index >= 16u * pc.items) return;
  uint item = index / 16u, j = index - 16u * item;
  float total = 0.0;
  for (uint c = 0u; c < CHUNKS; ++c) total += chunk_sums[(item * CHUNKS + c) * 16u + j];
  if (j < 12u) {
    pose_grad[12u * item + j] = total;
  } else {
    float scale = 1.0;
    if (HAS_CROP) scale = (j == 12u || j == 14u) ? float(pc.width) / crops[item].z : float(pc.height) / crops[item].w;
    k_grad[4u * item + (j - 12u)] = total * scale;
  }
}
