#version 450
#extension GL_GOOGLE_include_directive : require
// One invocation per pixel: lists the pixels with a neighbour (left, right, up, down) that shows another triangle,
// the only ones the antialiasing and its gradient have work for (render/antialias.comp,
// render/render_backward_edges.comp walk the list: on lavapipe an `if` body costs every lane whether or not it is
// taken, so the pair work is done only for listed pixels). Also copies the mask and colour image to the
// antialiased outputs, which the list walk then overwrites at the listed pixels.
#include "render_common.glsl"
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer Keys { uvec2 keys[]; };
layout(std430, binding = 1) writeonly buffer List { uint list[]; };      // [images, H * W]
layout(std430, binding = 2) buffer Counters { uint counters[]; };        // [images, 4]: word 3 = list length
layout(std430, binding = 3) readonly buffer MaskIn { float mask_in[]; };
layout(std430, binding = 4) readonly buffer RgbIn { float rgb_in[]; };
layout(std430, binding = 5) writeonly buffer MaskOut { float mask_out[]; };
layout(std430, binding = 6) writeonly buffer RgbOut { float rgb_out[]; };

#include "edge_pixels.glsl"

void main() {
  uint hw = pc.width * pc.height;
  uint x = gl_GlobalInvocationID.x, image = gl_WorkGroupID.y;
  if (x >= hw) return;
  uint row = x / pc.width, column = x - row * pc.width;
  if (on_an_edge(image, hw, x, row, column)) list[image * hw + atomicAdd(counters[4 * image + 3], 1u)] = x;
  uint plane = image * 3u * hw + x;
  mask_out[image * hw + x] = mask_in[image * hw + x];
  rgb_out[plane] = rgb_in[plane];
  rgb_out[plane + hw] = rgb_in[plane + hw];
  rgb_out[plane + 2u * hw] = rgb_in[plane + 2u * hw];
}
