// The tile pass, included by tiles64.comp and tiles32.comp: the large triangles of each image (and those crossing
// the near plane, clipped here), in 16 x 16 pixel tiles. A few workgroups per image walk the image's whole list,
// each taking every K-th tile of each triangle's box, so the cost follows the tiles actually covered (on lavapipe a
// workgroup with nothing to do still costs a full masked round). Lanes own the columns of a tile; its sixteen rows
// are written out, since lavapipe counts every loop iteration against one 65,535 budget per invocation: a workgroup
// stops at 60,000 and flags the image (counters word 1), and the Renderer reports it.
#ifndef VKPOSE_RENDER_TILES_GLSL
#define VKPOSE_RENDER_TILES_GLSL
#define SETUPS_BINDING 0
#include "render_common.glsl"
layout(local_size_x = 16) in;
layout(constant_id = 1) const bool CULL_BACK = false;
layout(constant_id = 2) const uint PASS = 0;
const int TILE = 16;  // must match kTile in render/renderer.cpp

layout(std430, binding = 1) readonly buffer Indices { uvec4 indices[]; };
layout(std430, binding = 2) readonly buffer Positions { vec4 positions[]; };
layout(std430, binding = 4) readonly buffer Big { uvec4 big[]; };
layout(std430, binding = 5) buffer Counters { uint counters[]; };

void test_pixel(uint pixel, float depth, uint id);

void main() {
  uint image = gl_WorkGroupID.y;
  uint count = min(counters[4 * image], pc.big_capacity);
  uint workgroups = gl_NumWorkGroups.x;
  int lane = int(gl_LocalInvocationID.x);
  uint budget = 0u;
  // Every lane walks the same entries: lane 0 loads each record and broadcasts it. Do-while loops, because
  // lavapipe runs a for loop's body once more than needed (and both sides of every if).
  uint e = 0u;
  do {
    uvec4 entry;
    if (gl_SubgroupInvocationID == 0u) entry = big[image * pc.big_capacity + min(e, pc.big_capacity - 1u)];
    entry = subgroupBroadcast(entry, 0u);
    bool live = e < count && budget < 60000u;
    ivec4 box = ivec4(entry.y & 0xffffu, entry.y >> 16, entry.z & 0xffffu, entry.z >> 16);
    uint slot = entry.x >> TRIANGLE_BITS, triangle = entry.x & TRIANGLE_MASK;
    ItemSetup s = shared_setup(image * pc.items_per_image + min(slot, pc.items_per_image - 1u), false);
    uvec4 idx;
    vec4 a, b, c;
    if (gl_SubgroupInvocationID == 0u) {
      idx = indices[s.mesh.x + min(triangle, max(s.mesh.y, 1u) - 1u)];
      a = positions[idx.x];
      b = positions[idx.y];
      c = positions[idx.z];
    }
    a = subgroupBroadcast(a, 0u);
    b = subgroupBroadcast(b, 0u);
    c = subgroupBroadcast(c, 0u);
    Tri t0, t1;
    ivec4 unused;
    int parts = setup_triangle(project(s, a.xyz), project(s, b.xyz), project(s, c.xyz), CULL_BACK, t0, t1, unused);
    ivec2 first_tile = box.xy / TILE, tiles = box.zw / TILE - first_tile + 1;
    uint tile_count = live ? uint(tiles.x * tiles.y) : 0u;
    uint j = gl_WorkGroupID.x;
    do {
      ivec2 tile = first_tile + ivec2(int(j % uint(tiles.x)), int(j / uint(tiles.x)));
      int tx = tile.x * TILE, ty = tile.y * TILE, x = tx + lane;
      bool column = j < tile_count && x >= box.x && x <= box.z;
      uint pixel = (image * pc.height + uint(ty)) * pc.width + uint(x);
      int part = 0;
      do {
        Tri t = part == 0 ? t0 : t1;
        bool on = column && part < parts;
#define TILE_ROW(r)                                                                                   \
        {                                                                                             \
          int y = ty + r;                                                                             \
          float depth;                                                                                \
          if (on && y >= box.y && y <= box.w && covers(t, vec2(x - pc.origin_x, y - pc.origin_y), depth)) \
            test_pixel(pixel + uint(r) * pc.width, depth, entry.x);                                   \
        }
        TILE_ROW(0) TILE_ROW(1) TILE_ROW(2) TILE_ROW(3) TILE_ROW(4) TILE_ROW(5) TILE_ROW(6) TILE_ROW(7)
        TILE_ROW(8) TILE_ROW(9) TILE_ROW(10) TILE_ROW(11) TILE_ROW(12) TILE_ROW(13) TILE_ROW(14) TILE_ROW(15)
#undef TILE_ROW
        budget += 1u;
      } while (++part < parts);
      j += workgroups;
      budget += 1u;
    } while (j < tile_count);
    budget += 1u;
  } while (++e < count && budget < 60000u);
  if (budget >= 60000u && e < count && gl_LocalInvocationID.x == 0u) atomicMax(counters[4 * image + 1], 1u);
}
#endif
