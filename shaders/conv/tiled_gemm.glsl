// GPU-profile core of the conv kernels: one 64x64 tile of C = A [M x K] * B [K x N] per workgroup of 256
// invocations (4x4 outputs each), K staged through shared memory 16 at a time. The including kernel defines
// float load_a(uint m, uint k) and float load_b(uint k, uint n), both 0 outside the matrix, and sets
// A_K_CONTIGUOUS / B_K_CONTIGUOUS to 1 where consecutive k are adjacent in memory, so that neighbouring
// invocations load neighbouring addresses.
#ifndef VKPOSE_TILED_GEMM_GLSL
#define VKPOSE_TILED_GEMM_GLSL
#define GEMM_TILE 64
#define GEMM_TILE_K 16
layout(local_size_x = 256) in;
shared float tile_a[GEMM_TILE_K][GEMM_TILE + 1];  // [k][m], padded against bank conflicts
shared float tile_b[GEMM_TILE_K][GEMM_TILE + 1];  // [k][n]

// acc[i][j] = C[m0 + tm + 16 i][n0 + tn + 16 j] with (tm, tn) = this invocation's position in a 16x16 grid.
void tiled_gemm(uint m0, uint n0, uint K, out float acc[4][4]) {
  uint t = gl_LocalInvocationIndex, tm = t / 16, tn = t % 16;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) acc[i][j] = 0.0;
  for (uint k0 = 0; k0 < K; k0 += GEMM_TILE_K) {
    for (uint e = t; e < GEMM_TILE * GEMM_TILE_K; e += 256) {
      uint ka = A_K_CONTIGUOUS == 1 ? e % GEMM_TILE_K : e / GEMM_TILE;
      uint ma = A_K_CONTIGUOUS == 1 ? e / GEMM_TILE_K : e % GEMM_TILE;
      tile_a[ka][ma] = k0 + ka < K ? load_a(m0 + ma, k0 + ka) : 0.0;
      uint kb = B_K_CONTIGUOUS == 1 ? e % GEMM_TILE_K : e / GEMM_TILE;
      uint nb = B_K_CONTIGUOUS == 1 ? e / GEMM_TILE_K : e % GEMM_TILE;
      tile_b[kb][nb] = k0 + kb < K ? load_b(k0 + kb, n0 + nb) : 0.0;
    }
    barrier();
    for (uint k = 0; k < GEMM_TILE_K; ++k) {
      float a[4], b[4];
      for (int i = 0; i < 4; ++i) a[i] = tile_a[k][tm + 16 * i];
      for (int j = 0; j < 4; ++j) b[j] = tile_b[k][tn + 16 * j];
      for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) acc[i][j] = fma(a[i], b[j], acc[i][j]);
    }
    barrier();
  }
}
#endif
