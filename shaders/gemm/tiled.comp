#version 450
#extension GL_GOOGLE_include_directive : require
// C = act(op(A) op(B) + bias + residual), the GPU variant: each workgroup stages BK-deep slices of a BM x BN
// output tile through shared memory, and each invocation accumulates TM x TN outputs strided by the workgroup size (so
// shared-memory reads are conflict-free and global stores coalesce). Tails are zero-filled, so any M, N, K work.
#include "activation.glsl"
layout(constant_id = 0) const bool TRANS_A = false;  // A stored [K, M]
layout(constant_id = 1) const bool TRANS_B = false;  // B stored [N, K]
layout(constant_id = 2) const bool HAS_BIAS = false;
layout(constant_id = 3) const int ACT = 0;
layout(local_size_x_id = 4, local_size_y_id = 5) in;  // invocations along N and M
layout(constant_id = 6) const uint TM = 4;
layout(constant_id = 7) const uint TN = 4;
layout(constant_id = 8) const uint BK = 16;
layout(constant_id = 9) const bool BIAS_PER_ROW = false;  // bias[m] (a 1x1 convolution's) instead of bias[n]
layout(constant_id = 10) const bool HAS_RESIDUAL = false;  // a tensor of C's layout added before the activation
const uint WX = gl_WorkGroupSize.x, WY = gl_WorkGroupSize.y;
const uint BM = WY * TM, BN = WX * TN, THREADS = WX * WY;
layout(std430, binding = 0) readonly buffer A { float a[]; };
layout(std430, binding = 1) readonly buffer B { float b[]; };
layout(std430, binding = 2) readonly buffer Bias { float bias[]; };
layout(std430, binding = 3) writeonly buffer C { float c[]; };
layout(std430, binding = 4) readonly buffer Res { float res[]; };
layout(push_constant) uniform Push {
  uint M, N, K;
  uint batch;
  uint tiles_m;                       // row tiles per batch entry
  uint lda, ldb;                      // row strides in floats
  uint a_stride, b_stride, c_stride;  // floats between batch entries (0: shared operand)
  float alpha;
} pc;

shared float As[BK * BM];  // [k][m]
shared float Bs[BK * BN];  // [k][n]

void main() {
  // Row tiles of all batch entries are folded into x and z; spare groups compute but store nothing.
  uint tile = gl_WorkGroupID.x + gl_WorkGroupID.z * gl_NumWorkGroups.x;
  uint bi = tile / pc.tiles_m;
  bool live = bi < pc.batch;
  bi = min(bi, pc.batch - 1);
  uint m0 = (tile - bi * pc.tiles_m) * BM;
  uint n0 = gl_WorkGroupID.y * BN;
  uint aoff = bi * pc.a_stride, boff = bi * pc.b_stride;
  uint tx = gl_LocalInvocationID.x, ty = gl_LocalInvocationID.y;
  uint tid = ty * WX + tx;

  float acc[TM][TN];
  for (uint i = 0; i < TM; ++i)
    for (uint j = 0; j < TN; ++j) acc[i][j] = 0.0;

  for (uint k0 = 0; k0 < pc.K; k0 += BK) {
    // Consecutive invocations read consecutive addresses of whichever dimension is contiguous in memory.
    for (uint e = tid; e < BK * BM; e += THREADS) {
      uint kk = TRANS_A ? e / BM : e % BK;
      uint mm = TRANS_A ? e % BM : e / BK;
      uint m = m0 + mm, k = k0 + kk;
      As[kk * BM + mm] = m < pc.M && k < pc.K ? a[aoff + (TRANS_A ? k * pc.lda + m : m * pc.lda + k)] : 0.0;
    }
    for (uint e = tid; e < BK * BN; e += THREADS) {
      uint kk = TRANS_B ? e % BK : e / BN;
      uint nn = TRANS_B ? e / BK : e % BN;
      uint n = n0 + nn, k = k0 + kk;
      Bs[kk * BN + nn] = n < pc.N && k < pc.K ? b[boff + (TRANS_B ? n * pc.ldb + k : k * pc.ldb + n)] : 0.0;
    }
    barrier();
    for (uint kk = 0; kk < BK; ++kk) {
      float av[TM], bv[TN];
      for (uint i = 0; i < TM; ++i) av[i] = As[kk * BM + ty + i * WY];
      for (uint j = 0; j < TN; ++j) bv[j] = Bs[kk * BN + tx + j * WX];
      for (uint i = 0; i < TM; ++i)
        for (uint j = 0; j < TN; ++j) acc[i][j] = fma(av[i], bv[j], acc[i][j]);
    }
    barrier();
  }

  uint coff = bi * pc.c_stride;
  for (uint j = 0; j < TN; ++j) {
    uint n = n0 + tx + j * WX;
    float bj = HAS_BIAS && !BIAS_PER_ROW && n < pc.N ? bias[n] : 0.0;
    for (uint i = 0; i < TM; ++i) {
      uint m = m0 + ty + i * WY;
      float bm = HAS_BIAS && BIAS_PER_ROW ? bias[min(m, pc.M - 1)] : bj;
      uint o = coff + m * pc.N + n;
      if (live && m < pc.M && n < pc.N)
        c[o] = activate(ACT, acc[i][j] + bm + (HAS_RESIDUAL ? res[o] : 0.0), pc.alpha);
    }
  }
}
