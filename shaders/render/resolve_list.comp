#version 450
#extension GL_GOOGLE_include_directive : require
// One invocation per output pixel: writes the empty-pixel values everywhere (background, depth 0, mask 0, xyz and
// normals 0, instance 0) and appends the covered pixels to their image's list for render/resolve.comp.
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool NORMALS = false;
layout(constant_id = 1) const bool INSTANCES = false;
// False when the grid covers the images exactly: then no bounds check puts every store under a branch.
layout(constant_id = 3) const bool GUARD = true;

layout(std430, binding = 0) readonly buffer Keys { uvec2 keys[]; };
layout(std430, binding = 1) writeonly buffer List { uint list[]; };
layout(std430, binding = 2) buffer Counters { uint counters[]; };
layout(std430, binding = 3) writeonly buffer Rgb { float rgb[]; };
layout(std430, binding = 4) writeonly buffer Depth { float depth_mm[]; };
layout(std430, binding = 5) writeonly buffer Mask { float mask[]; };
layout(std430, binding = 6) writeonly buffer Xyz { float xyz[]; };
layout(std430, binding = 7) writeonly buffer Normals { float normals[]; };
layout(std430, binding = 8) writeonly buffer Instances { int instances[]; };

void main() {
  uint hw = pc.width * pc.height;
  uint p = gl_GlobalInvocationID.x, image = gl_WorkGroupID.y;
  bool in_range = !GUARD || p < hw;
  if (GUARD) p = min(p, hw - 1u);
  uint pixel = image * hw + p;
  bool covered = in_range && keys[pixel].x != EMPTY_ID;
  if (covered) list[image * hw + atomicAdd(counters[4 * image + 2], 1u)] = p;
  if (in_range) {
    uint plane = image * 3u * hw + p;
    rgb[plane] = pc.background_r;
    rgb[plane + hw] = pc.background_g;
    rgb[plane + 2u * hw] = pc.background_b;
    depth_mm[pixel] = 0.0;
    mask[pixel] = 0.0;
    xyz[plane] = 0.0;
    xyz[plane + hw] = 0.0;
    xyz[plane + 2u * hw] = 0.0;
    if (NORMALS) {
      normals[plane] = 0.0;
      normals[plane + hw] = 0.0;
      normals[plane + 2u * hw] = 0.0;
    }
    if (INSTANCES) instances[pixel] = 0;
  }
}
