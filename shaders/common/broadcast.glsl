// Numpy-style broadcasting: output dims and per-operand element strides (0 along broadcast axes), up to rank 6.
#ifndef VKPOSE_BROADCAST_GLSL
#define VKPOSE_BROADCAST_GLSL
#define VKPOSE_MAX_RANK 6
struct BroadcastShape {
  uint count;
  uint rank;
  uint dims[VKPOSE_MAX_RANK];
  uint a_strides[VKPOSE_MAX_RANK];
  uint b_strides[VKPOSE_MAX_RANK];
};
// Element offsets into a and b for output element i (dims and strides are innermost-last).
uvec2 broadcast_offsets(BroadcastShape s, uint i) {
  uvec2 off = uvec2(0);
  for (int d = int(s.rank) - 1; d >= 0; --d) {
    uint c = i % s.dims[d];
    i /= s.dims[d];
    off += c * uvec2(s.a_strides[d], s.b_strides[d]);
  }
  return off;
}
#endif
