#include "layers/ops/matmul.h"

#include <cstdint>
#include <string>
#include <vector>

#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"

namespace vkp {

using namespace ops;

namespace {

struct GemmPush {
  uint32_t m, n, k;
  uint32_t batch;
  uint32_t tiles_m;                       // row tiles per batch entry
  uint32_t lda, ldb;                      // row strides of A and B as stored, in floats
  uint32_t a_stride, b_stride, c_stride;  // floats between batch entries, 0 for a shared operand
  float alpha;                            // activation parameter (ELU)
};

struct GemmDims {
  int64_t m = 0, n = 0, k = 0;
  Shape batch;  // leading dimensions of the result
};

// Checks operand shapes and returns the problem size, naming `op` and both shapes on a mismatch.
GemmDims gemm_dims(const char* op, const Tensor& a, const Tensor& b, bool ta, bool tb) {
  Shape sa = a.shape(), sb = b.shape();
  auto where = [&] { return fmt::format("{}: a {} and b {}", op, shape_str(sa), shape_str(sb)); };
  if (sa.size() < 2 || sb.size() < 2) fail("{}: both operands need at least 2 dimensions", where());
  GemmDims d;
  int64_t ka = ta ? sa[sa.size() - 2] : sa.back();
  d.m = ta ? sa.back() : sa[sa.size() - 2];
  int64_t kb = tb ? sb.back() : sb[sb.size() - 2];
  d.n = tb ? sb[sb.size() - 2] : sb.back();
  if (ka != kb) fail("{}: inner dimensions {} and {} differ", where(), ka, kb);
  d.k = ka;
  Shape ba(sa.begin(), sa.end() - 2), bb(sb.begin(), sb.end() - 2);
  if (!ba.empty() && !bb.empty() && ba != bb)
    fail("{}: batch dimensions {} and {} differ (one operand may be rank 2 and shared)", where(), shape_str(ba),
         shape_str(bb));
  d.batch = ba.empty() ? bb : ba;
  for (int64_t v : {d.m, d.n, d.k})
    if (v > int64_t(UINT32_MAX) / 8) fail("{}: dimension {} is too large", where(), v);
  return d;
}

struct PaddedOperand {
  Tensor t;
  uint32_t ld = 0;      // row stride in floats
  uint32_t stride = 0;  // floats between batch entries (0: shared)
};

// The CPU kernel loads blocks of 8 floats along each operand's contiguous dimension, so that dimension (its
// row stride) must be a multiple of 8; otherwise rows are copied into a zero-padded temporary first.
PaddedOperand pad_rows(const char* op, Tensor x) {
  Graph& g = x.graph();
  int64_t cols = x.dim(-1), rows = x.dim(-2);
  int64_t ld = (cols + 7) / 8 * 8;
  bool batched = x.rank() > 2;
  if (ld != cols) {
    Shape s = x.shape();
    s.back() = ld;
    Tensor y = g.temporary(std::string(op) + ".pad", s);
    int64_t blocks = y.numel() / 8;
    Node n = make_node(op, "gemm/pad", {in(x), out(y)}, grid_1d(blocks, 64));
    struct PadPush {
      uint32_t blocks, cols, ld;
    };
    n.set_push(PadPush{uint32_t(blocks), uint32_t(cols), uint32_t(ld)});
    g.dispatch(std::move(n));
    x = y;
  }
  return {x, uint32_t(ld), batched ? uint32_t(rows * ld) : 0u};
}

// Where a transposed A is copied to its plain layout first on the CPU path: a long reduction (K) over wide rows
// (N), so the GEMM's time grows past the copy's (`vkpose bench gemm`; docs/throughput.md).
constexpr int64_t kTransposeCopyMinK = 1536;
constexpr int64_t kTransposeCopyMinN = 1024;

// The gradient of a shared (rank 2) operand: the per-batch gradients summed over the batch.
Tensor sum_batch(Tensor g, int rank) { return rank > 2 || g.rank() == 2 ? g : sum_to(g, {g.dim(-2), g.dim(-1)}); }

}  // namespace

// One dispatch (plus padding copies on the CPU path): act(op(a) op(b) + bias + residual) for every batch entry;
// a or b (not both) may be rank 2 and shared by the batch.
Tensor ops::gemm(const char* op, Tensor a, Tensor b, Tensor bias, bool ta, bool tb, Activation act, BiasAlong along,
                 Tensor residual) {
  Graph& g = graph_of(op, {a, b, bias, residual});
  GemmDims d = gemm_dims(op, a, b, ta, tb);
  Shape out_shape = d.batch;
  out_shape.push_back(d.m);
  out_shape.push_back(d.n);
  int64_t batch = numel(d.batch);
  Tensor c = g.temporary(op, out_shape);
  const bool bias_rows = along == BiasAlong::Rows;
  if (bias.valid() && bias.shape() != Shape{bias_rows ? d.m : d.n})
    fail("{}: bias {} must be [{}], one value per {}", op, shape_str(bias.shape()), bias_rows ? d.m : d.n,
         bias_rows ? "row" : "column");
  if (residual.valid()) {
    require_f32(op, residual);
    if (residual.shape() != out_shape)
      fail("{}: residual '{}' has shape {}, the product {}", op, residual.name(), shape_str(residual.shape()),
           shape_str(out_shape));
  }

  // Spec constants 0..3 are shared by both kernels: TRANS_A, TRANS_B, HAS_BIAS, ACT; tiling follows.
  std::vector<uint32_t> spec = {uint32_t(ta), uint32_t(tb), uint32_t(bias.valid()), uint32_t(act)};
  PaddedOperand pa{a, uint32_t(a.dim(-1)), a.rank() > 2 ? uint32_t(d.m * d.k) : 0u};
  PaddedOperand pb{b, uint32_t(b.dim(-1)), b.rank() > 2 ? uint32_t(d.k * d.n) : 0u};
  std::string kernel;
  int64_t rows_per_group, cols_per_group;
  // The CPU kernel moves data as 64-bit words, so a device without shaderInt64 gets the GPU kernel too.
  if (gpu_profile(g) || !g.device().profile().int64) {
    // 16 x 16 invocations, 4 x 4 outputs each, K staged 16 deep: a 64 x 64 tile per workgroup.
    kernel = "gemm/tiled";
    spec.insert(spec.end(), {16, 16, 4, 4, 16, uint32_t(bias_rows), uint32_t(residual.valid())});
    rows_per_group = cols_per_group = 64;
  } else {
    // 24 rows x 128 columns (64 when N is narrow): larger tiles run faster still (32 x 256 by about 20%) but
    // LLVM's compile time grows with the square of the unrolled body (3 s here, 17 s for 32 x 256).
    kernel = "gemm/regtile";
    rows_per_group = 24;
    cols_per_group = d.n > 64 ? 128 : 64;
    spec.insert(spec.end(), {uint32_t(rows_per_group), uint32_t(cols_per_group / 64), uint32_t(bias_rows),
                             uint32_t(residual.valid())});
    if (ta && d.k >= kTransposeCopyMinK && d.n >= kTransposeCopyMinN) {
      // A stored [K, M] is read as 8 rows at one k per load, a walk down K with A's whole row stride between
      // loads: at 2048^3 it ran 1.6x slower than A's own rows (bench gemm), and a transposing copy of A first
      // made it 1.04x. The copy (the permute kernel) costs about as much as the strided walk on ViT-sized
      // products (K 197-1152, N 384-1152: 1.2-1.4x either way), so only long, wide products take it.
      a = transpose(a, -2, -1);
      spec[0] = 0;
      pa = {a, uint32_t(a.dim(-1)), a.rank() > 2 ? uint32_t(d.m * d.k) : 0u};
    }
    pa = pad_rows(op, a);
    pb = pad_rows(op, b);
  }
  int64_t tiles_m = (d.m + rows_per_group - 1) / rows_per_group;
  int64_t tiles_n = (d.n + cols_per_group - 1) / cols_per_group;
  if (tiles_n > 65535) fail("{}: {} columns exceed the workgroup grid", op, d.n);
  // Row tiles of every batch entry fold into x and z (each at most 65535); spare groups store nothing.
  int64_t count = tiles_m * batch;
  int64_t gz = (count + 65534) / 65535;
  int64_t gx = (count + gz - 1) / gz;
  if (gz > 65535) fail("{}: {} row tiles exceed the workgroup grid", op, count);

  // Without a bias or a residual their slots bind `a` again; HAS_BIAS = false and HAS_RESIDUAL = false keep the
  // kernel from reading them.
  Node n = make_node(op, kernel,
                     {in(pa.t), in(pb.t), in(bias.valid() ? bias : pa.t), out(c), in(residual.valid() ? residual : pa.t)},
                     {uint32_t(gx), uint32_t(tiles_n), uint32_t(gz)}, std::move(spec));
  n.set_push(GemmPush{uint32_t(d.m), uint32_t(d.n), uint32_t(d.k), uint32_t(batch), uint32_t(tiles_m), pa.ld, pb.ld,
                      pa.stride, pb.stride, uint32_t(d.m * d.n), 1.0f});
  // The CPU kernel reads A and B as RGBA32F texels where it can (gemm/regtile_texels): 1.5x at 1024^3.
  read_as_texels(g, n, {0, 1}, 4);
  g.dispatch(std::move(n));
  return c;
}

Tensor matmul(Tensor a, Tensor b, bool transpose_a, bool transpose_b) {
  const bool ta = transpose_a, tb = transpose_b;
  Graph& g = graph_of("matmul", {a, b});
  require_f32("matmul", a);
  require_f32("matmul", b);
  Tensor c = gemm("matmul", a, b, Tensor(), ta, tb, Activation::None);
  g.record("matmul", {a, b}, {c}, [a, b, ta, tb](const GradList& gc) -> GradList {
    Tensor dc = gc[0];
    Tensor da, db;
    if (a.requires_grad()) {
      // C = A B: dA = dC B^T; with A stored transposed, dA = B dC^T (and B's own transpose carries over).
      da = ta ? (tb ? matmul(b, dc, true, true) : matmul(b, dc, false, true))
              : (tb ? matmul(dc, b, false, false) : matmul(dc, b, false, true));
      da = sum_batch(da, a.rank());
    }
    if (b.requires_grad()) {
      if (b.rank() == 2 && a.rank() > 2 && !ta) {
        // A shared B sees every batch entry's rows: flatten them into M, one GEMM sums over the batch.
        Tensor af = reshape(a, {-1, a.dim(-1)});
        Tensor dcf = reshape(dc, {-1, dc.dim(-1)});
        db = tb ? matmul(dcf, af, true, false) : matmul(af, dcf, true, false);
      } else {
        db = tb ? (ta ? matmul(dc, a, true, true) : matmul(dc, a, true, false))
                : (ta ? matmul(a, dc, false, false) : matmul(a, dc, true, false));
        db = sum_batch(db, b.rank());
      }
    }
    return {da, db};
  });
  return c;
}

Tensor linear(Tensor x, Tensor weight, Tensor bias, Activation act, Tensor residual) {
  Graph& g = graph_of("linear", {x, weight, bias, residual});
  require_f32("linear", x);
  require_f32("linear", weight);
  if (weight.rank() != 2 || x.rank() < 1 || x.dim(-1) != weight.dim(1))
    fail("linear: x {} and weight {}: weight must be [out, in] with in = {}", shape_str(x.shape()),
         shape_str(weight.shape()), x.rank() ? x.dim(-1) : 0);
  int64_t out_features = weight.dim(0);
  if (bias.valid()) {
    require_f32("linear", bias);
    if (bias.shape() != Shape{out_features})
      fail("linear: bias {} must be [{}] for weight {}", shape_str(bias.shape()), out_features,
           shape_str(weight.shape()));
  }
  Shape out_shape = x.shape();
  out_shape.back() = out_features;
  if (residual.valid() && residual.shape() != out_shape)
    fail("linear: residual '{}' has shape {}, the output {} (x {}, weight {})", residual.name(),
         shape_str(residual.shape()), shape_str(out_shape), shape_str(x.shape()), shape_str(weight.shape()));
  // GELU's derivative needs its input, which a fused epilogue does not keep: it runs as its own op.
  Activation fused = act == Activation::GELU ? Activation::None : act;
  Tensor xf = reshape(x, {-1, x.dim(-1)});
  Tensor rf = residual.valid() ? reshape(residual, {-1, out_features}) : Tensor();
  Tensor y = gemm("linear", xf, weight, bias, false, true, fused, BiasAlong::Columns, rf);
  g.record("linear", {xf, weight, bias, rf}, {y}, [xf, weight, bias, rf, y, fused](const GradList& gy) -> GradList {
    // Every fused activation's derivative follows from its output (relu and elu are positive exactly
    // where their input is), so y stands in for the pre-activation.
    Tensor dz = fused == Activation::None ? gy[0] : activation_backward(gy[0], y, y, fused);
    Tensor dx = xf.requires_grad() ? matmul(dz, weight) : Tensor();
    Tensor dw = weight.requires_grad() ? matmul(dz, xf, true, false) : Tensor();
    Tensor db = bias.valid() && bias.requires_grad() ? sum(dz, {0}) : Tensor();
    Tensor dr = rf.valid() && rf.requires_grad() ? dz : Tensor();
    return {dx, dw, db, dr};
  });
  y = reshape(y, out_shape);
  return act == Activation::GELU ? gelu(y) : y;
}

}  // namespace vkp
