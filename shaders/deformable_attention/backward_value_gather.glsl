// Deterministic value gradient, step 3 of 3: one invocation per value row (n, s, m) with its D columns in
// registers. Position (y, x) of level l is corner c = (dy, dx) of exactly the samples whose top-left cell is
// (y - dy, x - dx); it sums coefficient_c * grad_out over those buckets, corners 0..3, samples in ascending
// (q, p) order: the same order on every run. Included by backward_value_gather{,_int64}.comp.
#include "index.glsl"
#include "sampling.glsl"
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer GradOut { float grad_out[]; };
layout(std430, binding = 0) readonly buffer GradOutBlocks { ROW_BLOCK_TYPE grad_out_blocks[]; };
layout(std430, binding = 1) readonly buffer Coefficients { float coef[]; };  // [N, Q, M, L, P, 4]
layout(std430, binding = 2) readonly buffer BucketEnd { uint bucket_end[]; };
layout(std430, binding = 3) readonly buffer Sorted { uint sorted[]; };
layout(std430, binding = 4) writeonly buffer GradValue { float grad_value[]; };
DEFINE_ROW_OPS(grad_out, grad_out, grad_out_blocks)

const uint BLOCK = 16384;

void main() {
  uint row = linear_invocation();  // (n, s, m)
  if (row >= pc.batch * pc.spatial * pc.heads) return;
  uint m = row % pc.heads, s = (row / pc.heads) % pc.spatial, n = row / (pc.heads * pc.spatial);
  uint l = 0;
  [[unroll]] for (uint k = 1; k < LEVELS; ++k)
    if (s >= pc.level_start[k]) l = k;
  uint W = pc.level_w[l];
  uint y = (s - pc.level_start[l]) / W, x = (s - pc.level_start[l]) % W;
  uint nm = n * pc.heads + m;
  uint ends = nm * pc.cells + level_cell_base(l);
  uint segment = (nm * LEVELS + l) * pc.queries * POINTS;
  float acc[D];
  [[unroll]] for (uint d = 0; d < D; ++d) acc[d] = 0.0;
  for (uint c = 0; c < 4; ++c) {
    uint cell = (y + 1 - c / 2) * (W + 1) + (x + 1 - c % 2);
    uint before = bucket_end[ends + max(cell, 1) - 1];  // in range even for cell 0
    uint begin = cell == 0 ? 0 : before, end = bucket_end[ends + cell];
    for (uint e0 = begin; e0 < end; e0 += BLOCK)
      for (uint e = e0; e < min(end, e0 + BLOCK); ++e) {
        uint entry = sorted[segment + e];
        uint query_row = (n * pc.queries + entry / POINTS) * pc.heads + m;  // (n, q, m)
        uint sample_index = query_row * SAMPLES + l * POINTS + entry % POINTS;
        grad_out_axpy(acc, coef[sample_index * 4 + c], query_row * D);
      }
  }
  [[unroll]] for (uint d = 0; d < D; ++d) grad_value[row * D + d] = acc[d];
}
