#version 450
#extension GL_GOOGLE_include_directive : require
// Antialiasing of the mask and the colour image at silhouette edges (render/edges.glsl), over the pixels that
// render/edge_list.comp listed (it copied every pixel's value first): each looks at its four neighbours and moves
// towards those whose pair's edge covers part of it. A few workgroups per image walk its list.
#define SETUPS_BINDING 1
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_CROP = false;

layout(std430, binding = 0) readonly buffer Keys { uvec2 keys[]; };  // (id, depth bits) per pixel
layout(std430, binding = 2) readonly buffer Indices { uvec4 indices[]; };
layout(std430, binding = 3) readonly buffer Positions { vec4 positions[]; };
layout(std430, binding = 4) readonly buffer Neighbours { ivec4 neighbours[]; };  // across edge i, -1: none
layout(std430, binding = 5) readonly buffer Intrinsics { vec4 intrinsics[]; };
layout(std430, binding = 6) readonly buffer Crops { vec4 crops[]; };
layout(std430, binding = 7) readonly buffer MaskIn { float mask_in[]; };   // [images, 1, H, W]
layout(std430, binding = 8) readonly buffer RgbIn { float rgb_in[]; };     // [images, 3, H, W]
layout(std430, binding = 9) writeonly buffer MaskOut { float mask_out[]; };
layout(std430, binding = 10) writeonly buffer RgbOut { float rgb_out[]; };
layout(std430, binding = 11) readonly buffer List { uint list[]; };        // [images, H * W] edge pixels
layout(std430, binding = 12) readonly buffer Counters { uint counters[]; };  // [images, 4]: word 3 = list length
#include "edges.glsl"

vec4 value(uint image, uint hw, uint p) {
  uint plane = image * 3u * hw + p;
  return vec4(mask_in[image * hw + p], rgb_in[plane], rgb_in[plane + hw], rgb_in[plane + 2u * hw]);
}

void main() {
  uint hw = pc.width * pc.height;
  uint image = gl_WorkGroupID.y;
  load_first_item(image);
  uint count = counters[4 * image + 3];
  uint stride = gl_NumWorkGroups.x * gl_WorkGroupSize.x;
  uint i = gl_GlobalInvocationID.x;
  do {  // do-while: lavapipe runs a for loop's body once more than needed
    bool live = i < count;
    uint x = live ? list[image * hw + i] : 0u;
    uvec2 rc = row_column(x);
    uint row = rc.x, column = rc.y;
    vec2 here = vec2(int(column) - pc.origin_x, int(row) - pc.origin_y);
    uint id = keys[image * hw + x].x;
    vec4 own = value(image, hw, x), result = own;
    for (uint d = 0u; d < 4u; ++d) {
      Neighbour n = neighbour(image, hw, x, row, column, here, id, d);
      if (n.e.found && n.this_moves) result += n.w * (value(image, hw, n.y) - own);
    }
    if (live) {
      uint plane = image * 3u * hw + x;
      mask_out[image * hw + x] = result.x;
      rgb_out[plane] = result.y;
      rgb_out[plane + hw] = result.z;
      rgb_out[plane + 2u * hw] = result.w;
    }
    i += stride;
  } while (i < count);
}
