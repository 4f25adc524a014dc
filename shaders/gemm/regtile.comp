#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
// texel variant: built again with OPERAND_TEXELS=1 as "gemm/regtile_texels" (cmake/shaders.cmake).
//
// C = act(op(A) op(B) + bias + residual), the CPU variant. No shared memory, no barrier().
//
// On lavapipe (Mesa 22) every buffer load inside a loop becomes a loop over the 8 SIMD lanes with a bounds
// check per lane and per component, whether or not its address is uniform (the scalar fast path exists only
// outside control flow); a u64vec4 component carries two floats, so one u64vec4 load (8 floats per lane) is
// the cheapest way in, and each loaded value must serve as many multiply-adds as possible. A workgroup of 8
// invocations owns R rows x 64G columns; invocation j owns columns n0 + 8j + c of each 64-column group.
// Per block of 8 k-steps it loads
//   A: R u64vec4 at addresses equal across the lanes (8 k-steps of one row, or 8 rows at one k when A is
//      stored transposed), which serve as broadcasts, each reused for 8G columns;
//   B: 8G u64vec4 per lane (8 columns at one k, or 8 k-steps of one column when B is stored transposed),
//      each reused for R rows;
// and does R x 8 x 8G multiply-adds. Every operand's contiguous dimension must be a multiple of 8 (the host pads
// it otherwise), with zeros past K wherever a load runs along K.
//
// Through storage buffers each of those loads is a loop over the lanes on Mesa 22 (a gather on Mesa 25); through
// texel buffers llvmpipe's texture path fetches the 8 lanes' texels without one, and the kernel runs 1.5x faster
// (1024^3: 51 -> 33 ms; docs/throughput.md). The result, C, is stored once, so it stays a storage buffer.
#include "activation.glsl"
layout(constant_id = 0) const bool TRANS_A = false;  // A stored [K, M]
layout(constant_id = 1) const bool TRANS_B = false;  // B stored [N, K]
layout(constant_id = 2) const bool HAS_BIAS = false;
layout(constant_id = 3) const int ACT = 0;
layout(constant_id = 4) const uint R = 24;  // rows per workgroup, a multiple of 8
layout(constant_id = 5) const uint G = 2;   // groups of 64 columns per workgroup
layout(constant_id = 6) const bool BIAS_PER_ROW = false;  // bias[m] (a 1x1 convolution's) instead of bias[n]
layout(constant_id = 7) const bool HAS_RESIDUAL = false;  // a tensor of C's layout added before the activation
const uint CN = 8 * G;                      // columns per invocation
layout(local_size_x = 8) in;

#if OPERAND_TEXELS
// A and B as RGBA32F texel buffers: block i of 8 floats is texels 2i and 2i + 1.
layout(binding = 0) uniform samplerBuffer a_texels;
layout(binding = 1) uniform samplerBuffer b_texels;
struct Block8 {
  vec4 lo, hi;
};
Block8 load_a(uint i) { return Block8(texelFetch(a_texels, int(2 * i)), texelFetch(a_texels, int(2 * i + 1))); }
Block8 load_b(uint i) { return Block8(texelFetch(b_texels, int(2 * i)), texelFetch(b_texels, int(2 * i + 1))); }
float part(Block8 v, uint i) { return i < 4 ? v.lo[i] : v.hi[i - 4]; }
#else
layout(std430, binding = 0) readonly buffer A { u64vec4 a[]; };
layout(std430, binding = 1) readonly buffer B { u64vec4 b[]; };
#define Block8 u64vec4
u64vec4 load_a(uint i) { return a[i]; }
u64vec4 load_b(uint i) { return b[i]; }
#endif
layout(std430, binding = 2) readonly buffer Bias { float bias[]; };
layout(std430, binding = 3) writeonly buffer C { u64vec4 c[]; };
layout(std430, binding = 3) writeonly buffer C1 { float c1[]; };  // the same output when N % 8 != 0
layout(std430, binding = 4) readonly buffer Res { u64vec4 res[]; };
layout(std430, binding = 4) readonly buffer Res1 { float res1[]; };
layout(push_constant) uniform Push {
  uint M, N, K;
  uint batch;
  uint tiles_m;                       // row tiles per batch entry
  uint lda, ldb;                      // row strides in floats (multiples of 8)
  uint a_stride, b_stride, c_stride;  // floats between batch entries (0: shared operand)
  float alpha;
} pc;

// Float i (0..7) of a block of eight, and two floats packed for a block store.
float part64(u64vec4 v, uint i) {
  uvec2 w = unpack32(v[i / 2]);
  return uintBitsToFloat(i % 2 == 0 ? w.x : w.y);
}
uint64_t pack2(float lo, float hi) { return packUint2x32(floatBitsToUint(vec2(lo, hi))); }
#if !OPERAND_TEXELS
float part(u64vec4 v, uint i) { return part64(v, i); }
#endif

void main() {
  // Row tiles of all batch entries are folded into x and z, so consecutive workgroups share a panel of B (it
  // stays in cache); spare groups compute but store nothing.
  uint tile = gl_WorkGroupID.x + gl_WorkGroupID.z * gl_NumWorkGroups.x;
  uint bi = tile / pc.tiles_m;
  bool live = bi < pc.batch;
  bi = min(bi, pc.batch - 1);
  uint m0 = (tile - bi * pc.tiles_m) * R;
  uint n0 = gl_WorkGroupID.y * 64 * G + gl_LocalInvocationID.x * 8;  // column g * 8 + c is n0 + 64 g + c
  uint a0 = bi * pc.a_stride / 8, b0 = bi * pc.b_stride / 8;
  uint lda8 = pc.lda / 8, ldb8 = pc.ldb / 8;
  // Rows and columns past the matrix read the last valid ones (finite values) and are never stored.
  uint arow[R];  // !TRANS_A: block index of row m0 + r; TRANS_A: of the 8 rows from m0 + 8r at k = 0
  [[unroll]] for (uint r = 0; r < R; ++r)
    arow[r] = TRANS_A ? (r < R / 8 ? a0 + min(m0 / 8 + r, lda8 - 1) : 0) : a0 + min(m0 + r, pc.M - 1) * lda8;
  uint bcol[CN];  // TRANS_B: block index of column j at k = 0
  uint bn[G];     // !TRANS_B: block of the 8 columns of group g at k = 0
  [[unroll]] for (uint j = 0; j < CN; ++j) bcol[j] = TRANS_B ? b0 + min(n0 + 64 * (j / 8) + j % 8, pc.N - 1) * ldb8 : 0;
  [[unroll]] for (uint g = 0; g < G; ++g) bn[g] = b0 + min(n0 + 64 * g, pc.ldb - 8) / 8;

  float acc[R][CN];
  [[unroll]] for (uint r = 0; r < R; ++r)
    [[unroll]] for (uint j = 0; j < CN; ++j) acc[r][j] = 0.0;

  uint blocks = (pc.K + 7) / 8;
  for (uint kb = 0; kb < blocks; ++kb) {
    uint k0 = kb * 8;
    Block8 av[R], bv[CN];
    [[unroll]] for (uint r = 0; r < R; ++r) {
      // TRANS_A: av[kk * R / 8 + g] holds rows m0 + 8g .. m0 + 8g + 7 at k0 + kk.
      uint kk = r / (R / 8), g = r % (R / 8);
      av[r] = TRANS_A ? load_a(arow[g] + min(k0 + kk, pc.K - 1) * lda8) : load_a(arow[r] + kb);
    }
    // TRANS_B: bv[j] holds column j's 8 k-steps; otherwise bv[8 g + kk] holds group g's 8 columns at k0 + kk.
    [[unroll]] for (uint j = 0; j < CN; ++j)
      bv[j] = TRANS_B ? load_b(bcol[j] + kb) : load_b(bn[j / 8] + min(k0 + j % 8, pc.K - 1) * ldb8);
    // B's 64G values of this block serve every row; row by row, the row's 8G accumulators stay in registers for
    // its 64G x 8 multiply-adds (in this order LLVM keeps them there and reads B from the stack).
    float bf[8][CN];
    [[unroll]] for (uint kk = 0; kk < 8; ++kk)
      [[unroll]] for (uint j = 0; j < CN; ++j) bf[kk][j] = TRANS_B ? part(bv[j], kk) : part(bv[j / 8 * 8 + kk], j % 8);
    [[unroll]] for (uint r = 0; r < R; ++r) {
      [[unroll]] for (uint kk = 0; kk < 8; ++kk) {
        // Loads along K see zero padding past K; transposed A reads clamped rows instead, so mask them here.
        float x = TRANS_A ? part(av[kk * (R / 8) + r / 8], r % 8) : part(av[r], kk);
        x = !TRANS_A || k0 + kk < pc.K ? x : 0.0;
        [[unroll]] for (uint j = 0; j < CN; ++j) acc[r][j] += x * bf[kk][j];
      }
    }
  }

  float bj[CN];
  [[unroll]] for (uint j = 0; j < CN; ++j)
    bj[j] = HAS_BIAS && !BIAS_PER_ROW ? bias[min(n0 + 64 * (j / 8) + j % 8, pc.N - 1)] : 0.0;
  uint c0 = bi * pc.c_stride;
  [[unroll]] for (uint r = 0; r < R; ++r) {
    uint m = m0 + r;
    float bm = HAS_BIAS && BIAS_PER_ROW ? bias[min(m, pc.M - 1)] : 0.0;
    [[unroll]] for (uint g = 0; g < G; ++g) {
      uint n = n0 + 64 * g;
      float v[8];
      [[unroll]] for (uint j = 0; j < 8; ++j) v[j] = acc[r][8 * g + j] + bj[8 * g + j] + bm;
      if (live && m < pc.M) {
        uint o = c0 + m * pc.N + n;
        if (pc.N % 8 == 0 && n < pc.N) {
          if (HAS_RESIDUAL) {
            u64vec4 rv = res[o / 8];
            [[unroll]] for (uint j = 0; j < 8; ++j) v[j] += part64(rv, j);
          }
          [[unroll]] for (uint j = 0; j < 8; ++j) v[j] = activate(ACT, v[j], pc.alpha);
          c[o / 8] = u64vec4(pack2(v[0], v[1]), pack2(v[2], v[3]), pack2(v[4], v[5]), pack2(v[6], v[7]));
        } else {
          [[unroll]] for (uint j = 0; j < 8; ++j)
            if (n + j < pc.N) c1[o + j] = activate(ACT, v[j] + (HAS_RESIDUAL ? res1[o + j] : 0.0), pc.alpha);
        }
      }
    }
  }
}
