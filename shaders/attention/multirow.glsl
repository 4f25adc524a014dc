// Shared by the CPU-profile "multirow" attention kernels (after attention_common.glsl and row_ops.glsl): softmax
// only, head dimensions multiples of 8 up to CHUNK (so D_REG = D, DV_REG = DV). A lane owns RQ consecutive rows
// of one (b, h) (queries for the forward and dQ, keys for dK / dV), so every row of the other side that the loop
// loads, 8 floats per load, serves RQ rows instead of one: on lavapipe the loads inside the loop, not the
// arithmetic, set the pace (each becomes a loop over the SIMD lanes).
#ifndef VKPOSE_ATTENTION_MULTIROW_GLSL
#define VKPOSE_ATTENTION_MULTIROW_GLSL
// 5 is WRITE_DS where a kernel has it.
layout(constant_id = 6) const uint RQ = 4;

// The lane's (b, h) and first row for `length` rows per (b, h); false past the last (b, h). Its rows are
// r0 .. r0 + RQ - 1, those from `length` on copies of the last row that are never stored.
bool lane_rows(uint length, out uint bh, out uint r0) {
  uint lane = linear_invocation(), lanes = (length + RQ - 1) / RQ;
  bh = lane / lanes;
  r0 = (lane % lanes) * RQ;
  return bh < pc.rows / length;
}
#endif
