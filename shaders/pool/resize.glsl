// Shared by the bilinear resize and its backward: the push constants (PlanePush in pool.cpp) and the tap tables
// that pool.cpp computes on the host (resize_axis), so that both directions read the same taps.
//   taps (i32):    row_lo[out_h] row_hi[out_h] col_lo[out_w] col_hi[out_w]
//                  row_first[in_h] row_end[in_h] col_first[in_w] col_end[in_w]
//   weights (f32): row_frac[out_h] col_frac[out_w]
// Output row o reads input rows row_lo[o] and row_hi[o] with weights 1 - row_frac[o] and row_frac[o]; input row
// i is read by output rows [row_first[i], row_end[i]). Columns likewise.
#ifndef VKPOSE_POOL_RESIZE_GLSL
#define VKPOSE_POOL_RESIZE_GLSL
layout(push_constant) uniform Push { uint planes; uint in_h; uint in_w; uint out_h; uint out_w; } pc;
layout(std430, binding = 1) readonly buffer Taps { int taps[]; };
layout(std430, binding = 2) readonly buffer Weights { float weights[]; };
uint row_lo(uint o) { return uint(taps[o]); }
uint row_hi(uint o) { return uint(taps[pc.out_h + o]); }
uint col_lo(uint o) { return uint(taps[2 * pc.out_h + o]); }
uint col_hi(uint o) { return uint(taps[2 * pc.out_h + pc.out_w + o]); }
uvec2 rows_reading(uint i) {
  uint at = 2 * (pc.out_h + pc.out_w);
  return uvec2(taps[at + i], taps[at + pc.in_h + i]);
}
uvec2 cols_reading(uint i) {
  uint at = 2 * (pc.out_h + pc.out_w + pc.in_h);
  return uvec2(taps[at + i], taps[at + pc.in_w + i]);
}
float row_frac(uint o) { return weights[o]; }
float col_frac(uint o) { return weights[pc.out_h + o]; }
#endif
