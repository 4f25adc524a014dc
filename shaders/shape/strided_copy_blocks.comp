#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
// texel variant: built again with OPERAND_TEXELS=1 as "shape/strided_copy_blocks_texels" (cmake/shaders.cmake).
// strided_copy.comp in blocks of 8 words (CPU profile), for layouts whose innermost dimension is contiguous on
// both sides and whose offsets and other strides are multiples of 8 (head permutes, slabs of contiguous rows):
// one invocation moves one u64vec4, so the index arithmetic (integer division, which lavapipe scalarizes per
// lane) is paid once per 8 elements. Dims, strides and offsets are in blocks. No branch around the copy: on
// lavapipe a load under a branch becomes a loop over the lanes, so spare invocations copy the last block again.
#include "index.glsl"
layout(local_size_x = 64) in;
layout(constant_id = 0) const int RANK = 6;
#if OPERAND_TEXELS
// The source as an RGBA32F texel buffer, block i in texels 2i and 2i + 1 (float tensors only: the words pass
// through a float fetch).
layout(binding = 0) uniform samplerBuffer src_texels;
uint64_t pack2(float lo, float hi) { return packUint2x32(floatBitsToUint(vec2(lo, hi))); }
u64vec4 load_src(uint i) {
  vec4 lo = texelFetch(src_texels, int(2 * i)), hi = texelFetch(src_texels, int(2 * i + 1));
  return u64vec4(pack2(lo.x, lo.y), pack2(lo.z, lo.w), pack2(hi.x, hi.y), pack2(hi.z, hi.w));
}
#else
layout(std430, binding = 0) readonly buffer Src { u64vec4 src[]; };
u64vec4 load_src(uint i) { return src[i]; }
#endif
layout(std430, binding = 1) writeonly buffer Dst { u64vec4 dst[]; };
layout(push_constant) uniform Push {
  uint count;
  uint src_offset;
  uint dst_offset;
  uint dims[6];
  uint src_strides[6];
  uint dst_strides[6];
} pc;
void main() {
  uint i = min(linear_invocation(), pc.count - 1);
  uint s = pc.src_offset, d = pc.dst_offset;
  for (int k = RANK - 1; k >= 0; --k) {
    uint c = i % pc.dims[k];
    i /= pc.dims[k];
    s += c * pc.src_strides[k];
    d += c * pc.dst_strides[k];
  }
  dst[d] = load_src(s);
}
