// Shared by the GPU-profile attention kernels: a workgroup of WG invocations owns WG consecutive rows (query
// rows, or key rows for dK / dV) of one (b, h) and streams the other side through shared memory, TILE rows
// at a time. These kernels need D, DV <= CHUNK (attention.cpp falls back to the per-row kernels).
#ifndef VKPOSE_ATTENTION_TILES_GLSL
#define VKPOSE_ATTENTION_TILES_GLSL
#extension GL_KHR_shader_subgroup_vote : require
layout(constant_id = 5) const uint WG = 32;
layout(constant_id = 6) const uint TILE = 16;
layout(local_size_x_id = 5) in;

// Copies `count` consecutive rows starting at src[base] into a tile (same row length). Call from uniform
// control flow, between barriers.
#define LOAD_TILE(tile, src, base, count, width)                                \
  for (uint e_ = gl_LocalInvocationID.x; e_ < (count) * (width); e_ += WG) { \
    tile[e_] = src[(base) + e_];                                              \
  }

shared uint any_flags[WG];  // one per subgroup: enough for any subgroup size

// True on every invocation when `x` holds on any. Call from uniform control flow.
bool workgroup_any(bool x) {
  bool s = subgroupAny(x);
  if (subgroupElect()) any_flags[gl_SubgroupID] = s ? 1u : 0u;
  barrier();
  bool r = false;
  for (uint g = 0; g < gl_NumSubgroups; ++g) r = r || any_flags[g] != 0u;
  barrier();
  return r;
}
#endif
