#version 450
#extension GL_GOOGLE_include_directive : require
// One invocation per pixel: marks the pixel's three gradient contributions empty (slot -1) before
// render/render_backward_edges.comp and render/render_backward.comp fill those of edge and covered pixels. With
// COLOUR_GRAD, also the largest |dL/d rgb| of the batch, which sets the scale of the colour gradient's fixed-point
// sums (colour_fixed_point.glsl): a maximum per workgroup, then one atomicMax of its bits (non-negative floats
// order as their bits do; a NaN's bits exceed every number's).
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool COLOUR_GRAD = false;
layout(constant_id = 1) const bool SLOTS = true;  // false: the gradient sums per workgroup (REDUCE), no slots

layout(std430, binding = 0) writeonly buffer Slots { int slots[]; };  // [images, 3, H, W]
layout(std430, binding = 1) readonly buffer GradRgb { float g_rgb[]; };  // [images, 3, H, W]
layout(std430, binding = 2) buffer Largest { uint largest[]; };          // [1]

shared uint lane_max[64];

void main() {
  uint hw = pc.width * pc.height;
  uint x = gl_GlobalInvocationID.x, image = gl_WorkGroupID.y, lane = gl_LocalInvocationID.x;
  bool live = x < hw;
  if (SLOTS && live)
    for (uint kind = 0u; kind < 3u; ++kind) slots[(image * 3u + kind) * hw + x] = -1;
  if (COLOUR_GRAD) {
    uint bits = 0u;
    if (live) {
      uint plane = image * 3u * hw + x;
      bits = max(floatBitsToUint(abs(g_rgb[plane])),
                 max(floatBitsToUint(abs(g_rgb[plane + hw])), floatBitsToUint(abs(g_rgb[plane + 2u * hw]))));
    }
    lane_max[lane] = bits;
    barrier();
    for (uint half_size = 32u; half_size > 0u; half_size >>= 1u) {
      if (lane < half_size) lane_max[lane] = max(lane_max[lane], lane_max[lane + half_size]);
      barrier();
    }
    if (lane == 0u && lane_max[0] != 0u) atomicMax(largest[0], lane_max[0]);
  }
}
