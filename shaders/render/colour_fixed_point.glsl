#ifndef VKPOSE_COLOUR_FIXED_POINT_GLSL
#define VKPOSE_COLOUR_FIXED_POINT_GLSL
// The gradient with respect to per-vertex colours, summed per vertex in 64-bit two's-complement fixed point held
// as two 32-bit words (low, high), so that the sum is the same whatever order the pixels' atomic adds land in (a
// float atomic sum is not) and only 32-bit atomics are needed. Each add puts the low word in with atomicAdd and
// carries into the high word when the low word wrapped: the number of wraps depends only on the total.
//
// The scale 2^e comes from m, the largest |dL/d rgb| of the batch (render/render_backward_clear.comp): every
// contribution g_albedo w_i is at most 3 m (|ambient| + |diffuse|) (3: the most the antialiasing's moves of the
// colour's gradient multiply it by; barycentrics at most 1), a vertex gets at most one per pixel of the batch, and
// e keeps that bound below 2^61.
// Needs render_common.glsl's push block.

float ldexp_split(float x, int e) { return ldexp(ldexp(x, e / 2), e - e / 2); }  // e may pass float's exponent range

int colour_exponent(float m) {
  float images = float(pc.items / pc.items_per_image);
  float bound = 3.03 * m * (abs(pc.ambient) + abs(pc.diffuse)) * images * float(pc.width * pc.height);
  int e;
  frexp(bound, e);  // bound < 2^e
  return 61 - e;
}

// (low, high) of -(low, high).
uvec2 negate64(uvec2 v) {
  uint lo = ~v.x + 1u;
  return uvec2(lo, ~v.y + (lo == 0u ? 1u : 0u));
}

#ifdef COLOUR_ACCUMULATOR
// Adds v 2^e, rounded, to the pair of words at 2k, 2k + 1.
void add_fixed(uint k, float v, int e) {
  float x = round(ldexp_split(v, e));
  if (x == 0.0) return;
  float a = abs(x);
  float high = floor(a * (1.0 / 4294967296.0));
  uvec2 word = uvec2(uint(a - high * 4294967296.0), uint(high));  // exact: a is an integer of 24 significant bits
  if (x < 0.0) word = negate64(word);
  uint old = atomicAdd(COLOUR_ACCUMULATOR[2u * k], word.x);
  uint carry = old + word.x < old ? 1u : 0u;
  if (word.y + carry != 0u) atomicAdd(COLOUR_ACCUMULATOR[2u * k + 1u], word.y + carry);
}
#endif

// The value of the words (low, high) at scale 2^e.
float fixed_value(uvec2 word, int e) {
  bool negative = int(word.y) < 0;
  if (negative) word = negate64(word);
  float magnitude = float(word.y) * 4294967296.0 + float(word.x);
  return (negative ? -1.0 : 1.0) * ldexp_split(magnitude, -e);
}

#endif
