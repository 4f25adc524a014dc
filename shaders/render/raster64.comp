#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_shader_atomic_int64 : require
// Depth test by one 64-bit atomicMin on (depth bits << 32 | triangle id): the nearest triangle wins, ties go to
// the smallest id. Positive floats order like their bit patterns.
layout(std430, binding = 2) buffer Keys { uint64_t keys[]; };  // [images, H, W]
#include "raster.glsl"
void test_pixel(uint pixel, float depth, uint id) {
  atomicMin(keys[pixel], uint64_t(floatBitsToUint(depth)) << 32 | uint64_t(id));
}
