#version 450
#extension GL_GOOGLE_include_directive : require
// One invocation per batch item: K adjusted for the crop window, the projection K' [R | t] in homogeneous pixel
// coordinates about the image origin, and the item's mesh record. A mesh id outside the library draws nothing.
#include "render_common.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const bool HAS_CROP = false;

layout(std430, binding = 0) readonly buffer MeshIds { int mesh_ids[]; };   // [B]
layout(std430, binding = 1) readonly buffer Poses { vec4 poses[]; };       // [B, 3, 4] rows of R | t (mm)
layout(std430, binding = 2) readonly buffer Intrinsics { vec4 intrinsics[]; };  // [B, 4] fx fy cx cy
layout(std430, binding = 3) readonly buffer Crops { vec4 crops[]; };       // [B, 4] x0 y0 width height
layout(std430, binding = 4) readonly buffer Table { uvec4 table[]; };      // [meshes, 8]
layout(std430, binding = 5) writeonly buffer Setups { ItemSetup setups[]; };

void main() {
  uint b = gl_GlobalInvocationID.x;
  if (b >= pc.items) return;
  vec4 k = adjusted_intrinsics(intrinsics[b], HAS_CROP ? crops[b] : vec4(1.0), HAS_CROP);
  precise float fx = k.x, fy = k.y, cx = k.z, cy = k.w;
  vec4 r0 = poses[3 * b], r1 = poses[3 * b + 1], r2 = poses[3 * b + 2];
  ItemSetup s;
  precise vec4 m0 = fx * r0 + cx * r2, m1 = fy * r1 + cy * r2;
  s.m0 = m0;
  s.m1 = m1;
  s.m2 = r2;
  s.r0 = r0;
  s.r1 = r1;
  s.r2 = r2;
  int mesh = mesh_ids[b];
  uint image = b / pc.items_per_image, slot = b % pc.items_per_image;
  if (mesh >= 0 && uint(mesh) < pc.mesh_count) {
    uvec4 t0 = table[2 * mesh], t1 = table[2 * mesh + 1];
    s.mesh = t0;
    s.extra = uvec4(t1.x, t1.y, image, slot);
  } else {
    s.mesh = uvec4(0u);
    s.extra = uvec4(0u, 0u, image, slot);
  }
  setups[b] = s;
}
