#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_shader_atomic_int64 : require
// Large triangles, 64-bit depth test (see raster64.comp).
layout(std430, binding = 3) buffer Keys { uint64_t keys[]; };
#include "tiles.glsl"
void test_pixel(uint pixel, float depth, uint id) {
  atomicMin(keys[pixel], uint64_t(floatBitsToUint(depth)) << 32 | uint64_t(id));
}
