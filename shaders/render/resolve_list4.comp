#version 450
#extension GL_GOOGLE_include_directive : require
// render/resolve_list.comp for images whose pixel count is a multiple of 4: four pixels a lane, so the empty-pixel
// values go out as vec4 stores (lavapipe's stores cost per instruction, not per byte).
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool NORMALS = false;
layout(constant_id = 1) const bool INSTANCES = false;
// False when the grid covers the images exactly: then no bounds check puts every store under a branch.
layout(constant_id = 3) const bool GUARD = true;

layout(std430, binding = 0) readonly buffer Keys { uvec4 keys[]; };  // two pixels per uvec4
layout(std430, binding = 1) writeonly buffer List { uint list[]; };
layout(std430, binding = 2) buffer Counters { uint counters[]; };
layout(std430, binding = 3) writeonly buffer Rgb { vec4 rgb[]; };
layout(std430, binding = 4) writeonly buffer Depth { vec4 depth_mm[]; };
layout(std430, binding = 5) writeonly buffer Mask { vec4 mask[]; };
layout(std430, binding = 6) writeonly buffer Xyz { vec4 xyz[]; };
layout(std430, binding = 7) writeonly buffer Normals { vec4 normals[]; };
layout(std430, binding = 8) writeonly buffer Instances { ivec4 instances[]; };

void main() {
  uint quads = pc.width * pc.height / 4u;
  uint quad = gl_GlobalInvocationID.x, image = gl_WorkGroupID.y;
  bool in_range = !GUARD || quad < quads;
  if (GUARD) quad = min(quad, quads - 1u);
  uint at = image * quads + quad;
  uvec4 k01 = keys[2u * at], k23 = keys[2u * at + 1u];
  uint p = 4u * quad, hw = 4u * quads;
  if (in_range && k01.x != EMPTY_ID) list[image * hw + atomicAdd(counters[4 * image + 2], 1u)] = p;
  if (in_range && k01.z != EMPTY_ID) list[image * hw + atomicAdd(counters[4 * image + 2], 1u)] = p + 1u;
  if (in_range && k23.x != EMPTY_ID) list[image * hw + atomicAdd(counters[4 * image + 2], 1u)] = p + 2u;
  if (in_range && k23.z != EMPTY_ID) list[image * hw + atomicAdd(counters[4 * image + 2], 1u)] = p + 3u;
  if (in_range) {
    uint plane = image * 3u * quads + quad;
    rgb[plane] = vec4(pc.background_r);
    rgb[plane + quads] = vec4(pc.background_g);
    rgb[plane + 2u * quads] = vec4(pc.background_b);
    depth_mm[at] = vec4(0.0);
    mask[at] = vec4(0.0);
    xyz[plane] = vec4(0.0);
    xyz[plane + quads] = vec4(0.0);
    xyz[plane + 2u * quads] = vec4(0.0);
    if (NORMALS) {
      normals[plane] = vec4(0.0);
      normals[plane + quads] = vec4(0.0);
      normals[plane + 2u * quads] = vec4(0.0);
    }
    if (INSTANCES) instances[at] = ivec4(0);
  }
}
