#version 450
#extension GL_GOOGLE_include_directive : require
// One invocation per pixel: marks the pixel's three gradient contributions empty (slot -1) before
// render/render_backward_edges.comp and render/render_backward.comp fill those of edge and covered pixels.
#include "render_common.glsl"
layout(local_size_x = 64) in;

layout(std430, binding = 0) writeonly buffer Slots { int slots[]; };  // [images, 3, H, W]

void main() {
  uint hw = pc.width * pc.height;
  uint x = gl_GlobalInvocationID.x, image = gl_WorkGroupID.y;
  if (x >= hw) return;
  for (uint kind = 0u; kind < 3u; ++kind) slots[(image * 3u + kind) * hw + x] = -1;
}
