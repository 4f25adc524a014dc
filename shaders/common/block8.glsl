// Blocks of eight floats for the CPU-profile elementwise kernels (BLOCK8): one invocation owns elements
// 8i .. 8i + 7 and stores them as one u64vec4. On lavapipe each store, and each load under a branch, is a loop
// over the SIMD lanes per component; eight floats in one 64-bit-component store, with no branch around it (the
// spare invocations of the last workgroup redo the last block), cost an eighth of the per-element form
// (gelu's backward in `bench vit`: 110-170 -> 70 ms).
#ifndef VKPOSE_BLOCK8_GLSL
#define VKPOSE_BLOCK8_GLSL
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
uint64_t pack2(float lo, float hi) { return packUint2x32(floatBitsToUint(vec2(lo, hi))); }
u64vec4 pack8(float v[8]) { return u64vec4(pack2(v[0], v[1]), pack2(v[2], v[3]), pack2(v[4], v[5]), pack2(v[6], v[7])); }
// Float e (0..7) of a block.
float unpack8(u64vec4 w, uint e) {
  uvec2 pair = unpack32(w[e / 2]);
  return uintBitsToFloat(e % 2 == 0 ? pair.x : pair.y);
}
// The block of invocation `i` among `count` floats (count a multiple of 8): the last one for spare invocations.
uint block8_index(uint i, uint count) { return min(i, count / 8 - 1); }
#endif
