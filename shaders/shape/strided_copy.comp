#version 450
#extension GL_GOOGLE_include_directive : require
// texel variant: built again with OPERAND_TEXELS=1 as "shape/strided_copy_texels" (cmake/shaders.cmake).
// dst[dst_offset + sum c_d * dst_strides[d]] = src[src_offset + sum c_d * src_strides[d]] for every coordinate c of
// `dims` (innermost last). Serves permute, slice, concat and the slice backward. Elements are copied as raw
// 32-bit words, so one kernel moves f32 and integer tensors alike. RANK (1..6) unrolls the index loop.
#include "index.glsl"
layout(local_size_x = 256) in;
layout(constant_id = 0) const int RANK = 6;
#if OPERAND_TEXELS
// The source as an R32F texel buffer (float tensors only: the words pass through a float fetch).
layout(binding = 0) uniform samplerBuffer src_texels;
uint load_src(uint i) { return floatBitsToUint(texelFetch(src_texels, int(i)).r); }
#else
layout(std430, binding = 0) readonly buffer Src { uint src[]; };
uint load_src(uint i) { return src[i]; }
#endif
layout(std430, binding = 1) writeonly buffer Dst { uint dst[]; };
layout(push_constant) uniform Push {
  uint count;
  uint src_offset;
  uint dst_offset;
  uint dims[6];
  uint src_strides[6];
  uint dst_strides[6];
} pc;
void main() {
  uint i = linear_invocation();
  if (i >= pc.count) return;
  uint s = pc.src_offset, d = pc.dst_offset;
  for (int k = RANK - 1; k >= 0; --k) {
    uint c = i % pc.dims[k];
    i /= pc.dims[k];
    s += c * pc.src_strides[k];
    d += c * pc.dst_strides[k];
  }
  dst[d] = load_src(s);
}
