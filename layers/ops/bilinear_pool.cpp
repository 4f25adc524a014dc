#include "layers/ops/bilinear_pool.h"

#include <array>
#include <cmath>
#include <limits>
#include <string>

#include "layers/ops/eltwise.h"
#include "layers/ops/matmul.h"
#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"

namespace vkp {

using namespace ops;

namespace {

constexpr int64_t kChunk = 1024;  // columns per partial sum (far below lavapipe's loop limit)

struct PartialPush {
  uint32_t rows, cols, chunks, chunk;
  float scale, eps;
};
struct ApplyPush {
  uint32_t cols;
  float scale, eps;
};

// The elementwise kernels' grid: x = column (256 per group), y = row.
std::array<uint32_t, 3> grid_rows(const Tensor& z) { return {uint32_t((z.dim(1) + 255) / 256), uint32_t(z.dim(0)), 1}; }

// Per-row sums over z [rows, cols] of f(scale z)^2, or of f(scale z) grad_out when grad_out is valid: partial sums
// per chunk, then one sum over the chunks. No gradient is recorded (the callers' rules account for these).
Tensor row_sums(const std::string& op, Tensor z, Tensor grad_out, float scale_by, const BilinearPoolOptions& o) {
  Graph& g = z.graph();
  int64_t rows = z.dim(0), cols = z.dim(1), chunks = (cols + kChunk - 1) / kChunk;
  Tensor partial = g.temporary(op + ".partial", {rows, chunks});
  bool with_grad = grad_out.valid();
  Node n = make_node(op, "bilinear_pool/row_partial", {in(z), in(with_grad ? grad_out : z), out(partial)},
                     grid_1d(rows * chunks, 64), {uint32_t(o.signed_sqrt), uint32_t(with_grad)});
  n.set_push(PartialPush{uint32_t(rows), uint32_t(cols), uint32_t(chunks), uint32_t(kChunk), scale_by, o.eps});
  g.dispatch(std::move(n));
  return sum(partial, {1});
}

// out = f(scale z) / |f(scale z)| per row of z [rows, cols] (the options pick f and whether to normalize).
Tensor signed_sqrt_normalize(Tensor z, float scale_by, const BilinearPoolOptions& o) {
  const char* op = "bilinear_pool";
  Graph& g = z.graph();
  int64_t cols = z.dim(1);
  Tensor sum_sq = o.l2_normalize ? row_sums(op, z, Tensor(), scale_by, o) : Tensor();
  Tensor y = g.temporary(op, z.shape());
  std::vector<uint32_t> spec = {uint32_t(o.signed_sqrt), uint32_t(o.l2_normalize)};
  Node n =
      make_node(op, "bilinear_pool/normalize", {in(z), in(o.l2_normalize ? sum_sq : z), out(y)}, grid_rows(z), spec);
  n.set_push(ApplyPush{uint32_t(cols), scale_by, o.eps});
  g.dispatch(std::move(n));
  g.record(op, {z}, {y}, [z, sum_sq, scale_by, o, cols, spec](const GradList& gy) -> GradList {
    Graph& g = z.graph();
    const std::string name = "bilinear_pool_backward";
    Tensor dot = o.l2_normalize ? row_sums(name, z, gy[0], scale_by, o) : Tensor();
    Tensor gz = g.temporary(name, z.shape());
    Node n = make_node(name, "bilinear_pool/normalize_backward",
                       {in(gy[0]), in(z), in(o.l2_normalize ? sum_sq : z), in(o.l2_normalize ? dot : z), out(gz)},
                       grid_rows(z), spec);
    n.set_push(ApplyPush{uint32_t(cols), scale_by, o.eps});
    g.dispatch(std::move(n));
    return {gz};
  });
  return y;
}

}  // namespace

Tensor bilinear_pool(Tensor a, Tensor b, BilinearPoolOptions o) {
  const char* op = "bilinear_pool";
  graph_of(op, {a, b});
  if (!a.valid() || !b.valid()) fail("{}: both feature maps must be valid tensors", op);
  require_f32(op, a);
  require_f32(op, b);
  for (const Tensor* t : {&a, &b})
    if (t->rank() != 4)
      fail("{}: feature map '{}' must be [B, C, H, W], has shape {}", op, t->name(), shape_str(t->shape()));
  if (a.dim(0) != b.dim(0) || a.dim(2) != b.dim(2) || a.dim(3) != b.dim(3))
    fail("{}: feature maps '{}' {} and '{}' {} must share the batch and the locations (H, W)", op, a.name(),
         shape_str(a.shape()), b.name(), shape_str(b.shape()));
  if (!(o.eps >= 0.0f) || !std::isfinite(o.eps)) fail("{}: eps must be finite and non-negative, is {}", op, o.eps);
  int64_t batch = a.dim(0), c = a.dim(1), d = b.dim(1), hw = a.dim(2) * a.dim(3);
  if (uint64_t(batch * c * d) > std::numeric_limits<uint32_t>::max() || batch > 65535 || c * d > 65535 * 256)
    fail("{}: the pooled output [{}, {}] exceeds 32-bit indexing or the workgroup grid", op, batch, c * d);
  // The sum over locations of a_l b_l^T is one batched GEMM over [B, C, HW] x [B, D, HW]^T; the mean's 1 / HW rides
  // on the normalization kernel.
  Tensor z = matmul(reshape(a, {batch, c, hw}), reshape(b, {batch, d, hw}), false, true);
  z = reshape(z, {batch, c * d});
  float scale_by = float(1.0 / double(hw));
  if (!o.signed_sqrt && !o.l2_normalize) return scale(z, scale_by);
  return signed_sqrt_normalize(z, scale_by, o);
}

Tensor bilinear_pool(Tensor x, BilinearPoolOptions o) { return bilinear_pool(x, x, o); }

}  // namespace vkp
