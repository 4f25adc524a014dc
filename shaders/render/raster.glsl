// The raster pass, included by raster64.comp and raster32.comp (which define test_pixel()): one invocation per
// (triangle, item). Triangles whose pixel box is small are rasterized here, one pixel after another; larger ones
// go to the image's large-triangle list for the tile pass (render/tiles*.comp), so that one big triangle does
// not keep the other lanes of its SIMD group waiting, and no loop runs past lavapipe's iteration cap; so do the
// few that cross the near plane (the tile pass clips them).
#ifndef VKPOSE_RENDER_RASTER_GLSL
#define VKPOSE_RENDER_RASTER_GLSL
#define SETUPS_BINDING 0
#include "render_common.glsl"
layout(local_size_x = 64) in;
// Pixel boxes larger than this go to the tile pass.
layout(constant_id = 0) const uint BIG_AREA = 256;
layout(constant_id = 1) const bool CULL_BACK = false;
// Two-pass 32-bit variant: pass 0 finds the nearest depth (and fills the large-triangle list), pass 1 the
// smallest triangle id at that depth. The 64-bit variant has one pass.
layout(constant_id = 2) const uint PASS = 0;
const uint TRIANGLES_PER_LANE = 8u;  // must match kTrianglesPerLane in render/renderer.cpp

// The three corners of each triangle, (x, y, z, 0) each: contiguous per lane, no index indirection.
layout(std430, binding = 1) readonly buffer Corners { vec4 corners[]; };
layout(std430, binding = 3) buffer Big { uvec4 big[]; };        // [images, big_capacity]
layout(std430, binding = 4) buffer Counters { uint counters[]; };  // [images, 4]: large triangles found, ...

void test_pixel(uint pixel, float depth, uint id);

void main() {
  ItemSetup s = shared_setup(gl_WorkGroupID.y, false);
  uint image = s.extra.z;
  // Several triangles per lane (do-while: a for loop runs its body once more), so the item's record is loaded
  // once for all of them.
  uint k = 0u;
  do {
    uint triangle = (gl_WorkGroupID.x * TRIANGLES_PER_LANE + k) * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    bool valid = triangle < s.mesh.y;
    // Loads outside branches (every lane in range), so lavapipe does them as vector gathers.
    uint corner = 3u * (s.mesh.x + (valid ? triangle : 0u));
    vec3 p0 = project(s, corners[corner].xyz), p1 = project(s, corners[corner + 1u].xyz),
         p2 = project(s, corners[corner + 2u].xyz);
    float zmin = min(p0.z, min(p1.z, p2.z)), zmax = max(p0.z, max(p1.z, p2.z));
    bool crossing = zmin < pc.near_mm;
    vec2 u0 = p0.xy / p0.z, u1 = p1.xy / p1.z, u2 = p2.xy / p2.z;
    Tri t;
    bool drawn = make_tri(u0, u1, u2, vec3(p0.z, p1.z, p2.z), CULL_BACK, t) || crossing;
    ivec4 box = crossing ? ivec4(0, 0, pc.width - 1, pc.height - 1)
                         : pixel_box(vec4(min(u0, min(u1, u2)), max(u0, max(u1, u2))));
    int area = (box.z - box.x + 1) * (box.w - box.y + 1);
    drawn = drawn && valid && zmax >= pc.near_mm && zmin <= pc.far_mm && box.x <= box.z && box.y <= box.w;
    bool listed = drawn && (crossing || area > int(BIG_AREA));
    uint id = s.extra.w << TRIANGLE_BITS | triangle;
    // Counted even past the list's capacity: the host reports those as dropped.
    if (PASS == 0 && listed) {
      uint entry = atomicAdd(counters[4 * image], 1u);
      if (entry < pc.big_capacity)
        big[image * pc.big_capacity + entry] = uvec4(id, uint(box.x) | uint(box.y) << 16, uint(box.z) | uint(box.w) << 16, 0u);
    }
    int pixels = drawn && !listed ? area : 0;
    uint row = (image * pc.height + uint(box.y)) * pc.width;
    int x = box.x, y = box.y, i = 0;
    do {
      float depth;
      if (i < pixels && covers(t, vec2(x - pc.origin_x, y - pc.origin_y), depth)) test_pixel(row + uint(x), depth, id);
      if (++x > box.z) {
        x = box.x;
        ++y;
        row += pc.width;
      }
    } while (++i < pixels);
  } while (++k < TRIANGLES_PER_LANE);
}
#endif
