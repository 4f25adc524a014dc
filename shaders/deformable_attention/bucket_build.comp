#version 450
#extension GL_GOOGLE_include_directive : require
// Deterministic value gradient, step 2 of 3: a stable counting sort of the samples of one (n, m, level) into
// buckets by their top-left cell, one invocation per (level, n, m) walking its samples in (q, p) order, so
// every bucket lists its samples in ascending order without atomics. Afterwards bucket_end[c] is the end of
// cell c's entries in `sorted` (its start is bucket_end[c - 1], or 0 for the first cell).
// Loops are split into blocks: lavapipe stops a loop after 65,535 iterations.
#include "index.glsl"
#include "sampling.glsl"
layout(local_size_x = 8) in;  // lavapipe spreads workgroups, not invocations, over its threads
layout(std430, binding = 0) readonly buffer Cells { int cells[]; };     // [N, Q, M, L, P], -1: no cell
layout(std430, binding = 1) buffer BucketEnd { uint bucket_end[]; };    // [N, M, cells]
layout(std430, binding = 2) writeonly buffer Sorted { uint sorted[]; };  // [N, M, L, Q * P]: q * P + p

const uint BLOCK = 16384;

void main() {
  uint invocation = linear_invocation();
  uint nm_count = pc.batch * pc.heads;
  if (invocation >= LEVELS * nm_count) return;
  uint l = invocation / nm_count, nm = invocation % nm_count;  // level-major: a workgroup shares its level
  uint n = nm / pc.heads, m = nm % pc.heads;
  uint rows = pc.level_h[l] + 1, cols = pc.level_w[l] + 1, count = rows * cols;
  uint ends = nm * pc.cells + level_cell_base(l);
  uint segment = (nm * LEVELS + l) * pc.queries * POINTS;
  uint first_sample = (n * pc.queries * pc.heads + m) * SAMPLES + l * POINTS;  // (n, q = 0, m, l, p = 0)
  uint query_stride = pc.heads * SAMPLES;

  for (uint r = 0; r < rows; ++r)
    for (uint c = 0; c < cols; ++c) bucket_end[ends + r * cols + c] = 0;
  // bucket_end[c + 1] = the number of samples in cell c ...
  for (uint q0 = 0; q0 < pc.queries; q0 += BLOCK)
    for (uint q = q0; q < min(pc.queries, q0 + BLOCK); ++q)
      for (uint p = 0; p < POINTS; ++p) {
        int cell = cells[first_sample + q * query_stride + p];
        if (cell >= 0 && uint(cell) + 1 < count) bucket_end[ends + uint(cell) + 1] += 1;
      }
  // ... its inclusive prefix sum: bucket_end[c] = the start of cell c ...
  uint total = 0;
  for (uint r = 0; r < rows; ++r)
    for (uint c = 0; c < cols; ++c) {
      uint at = ends + r * cols + c;
      total += bucket_end[at];
      bucket_end[at] = total;
    }
  // ... and placing each sample at its cell's cursor moves bucket_end[c] to the end of cell c.
  for (uint q0 = 0; q0 < pc.queries; q0 += BLOCK)
    for (uint q = q0; q < min(pc.queries, q0 + BLOCK); ++q)
      for (uint p = 0; p < POINTS; ++p) {
        int cell = cells[first_sample + q * query_stride + p];
        if (cell < 0) continue;
        uint at = ends + uint(cell);
        uint slot = bucket_end[at];
        bucket_end[at] = slot + 1;
        sorted[segment + slot] = q * POINTS + p;
      }
}
