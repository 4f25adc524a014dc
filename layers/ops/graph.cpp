#include "layers/ops/graph.h"

#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "layers/ops/eltwise.h"
#include "layers/ops/matmul.h"
#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"

namespace vkp {

using namespace ops;

// The dense N x N products (the adjacency's Gram matrix, L~ P_k) are GEMMs through matmul. The passes over A (degree,
// D^-1/2 A D^-1/2 and the shift by I) are two fused kernels forward and two backward: composed from sum / mul / scale
// with autograd they measured 4-16x slower (`vkpose bench graph`). The polynomial basis has one backward rule for the
// whole recurrence, which saves the per-order dL~ products' accumulation and the concat / slice copies.

namespace {

constexpr float kNormEps = 1e-12f;  // the clamp of |x_i| in cosine_adjacency (F.normalize's default)

struct RowsPush {
  uint32_t rows, cols;
  float eps;
};
struct ClampPush {
  uint32_t count;
  float eps;
};
struct DegreePush {
  uint32_t rows, n;
};
struct MatrixPush {
  uint32_t n;
  float c0, c1;
};
struct ReducePush {
  uint32_t rows, n;
  float c1;
};
struct BackwardPush {
  uint32_t n;
  float c1;
};
struct StepPush {
  uint32_t count, c, stride, offset;
  float alpha, beta;
};

void require_u32_count(const char* op, const Tensor& t) {
  if (uint64_t(t.numel()) > std::numeric_limits<uint32_t>::max())
    fail("{}: '{}' of shape {} has more elements than 32-bit indexing allows", op, t.name(), shape_str(t.shape()));
}

// A batch of square matrices [..., N, N] with N >= 1.
int64_t require_square(const char* op, const char* what, const Tensor& t) {
  if (!t.valid()) fail("{}: {} is not a valid tensor", op, what);
  require_f32(op, t);
  if (t.rank() < 2 || t.dim(-1) != t.dim(-2) || t.dim(-1) < 1)
    fail("{}: {} '{}' must be [..., N, N], has shape {}", op, what, t.name(), shape_str(t.shape()));
  require_u32_count(op, t);
  return t.dim(-1);
}

// The grid of the elementwise kernels over a batch of [n, n] matrices: x = column (64 per group), y = row, z = matrix.
std::array<uint32_t, 3> grid_matrices(const char* op, const Tensor& t) {
  int64_t n = t.dim(-1), batch = t.numel() / (n * n);
  if (n > 65535 || batch > 65535)
    fail("{}: '{}' {} exceeds the workgroup grid (at most 65535 nodes and 65535 matrices)", op, t.name(),
         shape_str(t.shape()));
  return {uint32_t((n + 63) / 64), uint32_t(n), uint32_t(batch)};
}

// The grid of the kernels over [rows, c] blocks: x = channel (64 per group), y and z = row.
std::array<uint32_t, 3> grid_rows(int64_t rows, int64_t c) {
  int64_t z = (rows + 65534) / 65535;
  return {uint32_t((c + 63) / 64), uint32_t((rows + z - 1) / z), uint32_t(z)};
}

void require_lambda_max(const char* op, float lambda_max) {
  if (!(lambda_max > 0.0f) || !std::isfinite(lambda_max))
    fail("{}: lambda_max must be positive, is {}", op, lambda_max);
}

// Rows of x divided by max(|row|, kNormEps), with its gradient.
Tensor normalize_rows(const char* op, Tensor x) {
  Graph& g = x.graph();
  int64_t cols = x.dim(-1), rows = x.numel() / cols;
  std::string name = std::string(op) + ".normalize";
  Tensor y = g.temporary(name, x.shape());
  Node n = make_node(name, "graph/row_normalize", {in(x), out(y)}, grid_1d(rows, 64));
  n.set_push(RowsPush{uint32_t(rows), uint32_t(cols), kNormEps});
  g.dispatch(std::move(n));
  g.record(name, {x}, {y}, [x, name, rows, cols](const GradList& gy) -> GradList {
    Graph& g = x.graph();
    Tensor gx = g.temporary(name + "_backward", x.shape());
    Node n =
        make_node(name + "_backward", "graph/row_normalize_backward", {in(gy[0]), in(x), out(gx)}, grid_1d(rows, 64));
    n.set_push(RowsPush{uint32_t(rows), uint32_t(cols), kNormEps});
    g.dispatch(std::move(n));
    return {gx};
  });
  return y;
}

// out = c0 I - c1 D^-1/2 A D^-1/2 (d = row sums of A) and its gradient with respect to A, through D as well.
Tensor laplacian_of(const char* op, Tensor a, float c0, float c1) {
  Graph& g = a.graph();
  int64_t n = a.dim(-1), rows = a.numel() / n;
  Shape batch_rows = a.shape();
  batch_rows.pop_back();
  Tensor r = g.temporary(std::string(op) + ".inv_sqrt_degree", batch_rows);
  Node nd = make_node(std::string(op) + ".degree", "graph/degree", {in(a), out(r)}, grid_1d(rows, 64));
  nd.set_push(DegreePush{uint32_t(rows), uint32_t(n)});
  g.dispatch(std::move(nd));
  Tensor l = g.temporary(op, a.shape());
  Node nl = make_node(op, "graph/laplacian", {in(a), in(r), out(l)}, grid_matrices(op, a));
  nl.set_push(MatrixPush{uint32_t(n), c0, c1});
  g.dispatch(std::move(nl));
  std::string name = std::string(op) + "_backward";
  g.record(op, {a}, {l}, [a, r, name, n, rows, c1](const GradList& gl) -> GradList {
    Graph& g = a.graph();
    Tensor q = g.temporary(name + ".degree", r.shape());
    Node nq = make_node(name + ".degree", "graph/laplacian_backward_reduce", {in(gl[0]), in(a), in(r), out(q)},
                        grid_1d(rows, 64));
    nq.set_push(ReducePush{uint32_t(rows), uint32_t(n), c1});
    g.dispatch(std::move(nq));
    Tensor ga = g.temporary(name, a.shape());
    Node ng =
        make_node(name, "graph/laplacian_backward", {in(gl[0]), in(r), in(q), out(ga)}, grid_matrices(name.c_str(), a));
    ng.set_push(BackwardPush{uint32_t(n), c1});
    g.dispatch(std::move(ng));
    return {ga};
  });
  return l;
}

// Writes alpha a + beta b (b optional) into block `block` of `stacked` [..., (K + 1) C], and returns it as its own
// tensor when `keep` (the next product's operand). No gradient is recorded: graph_poly_basis differentiates the
// whole recurrence. An unused write slot binds a tensor the node writes anyway: synchronization validation counts
// every writeonly binding as written.
Tensor basis_step(Tensor a, Tensor b, float alpha, float beta, Tensor stacked, int block, bool keep) {
  Graph& g = a.graph();
  int64_t c = a.dim(-1), rows = a.numel() / c;
  Tensor y = keep ? g.temporary("graph_poly_basis.p" + std::to_string(block), a.shape()) : Tensor();
  Node n = make_node("graph_poly_basis", "graph/basis_step",
                     {in(a), in(b.valid() ? b : a), out(keep ? y : stacked), out(stacked)}, grid_rows(rows, c),
                     {uint32_t(b.valid()), uint32_t(keep)});
  n.set_push(StepPush{uint32_t(rows), uint32_t(c), uint32_t(stacked.dim(-1)), uint32_t(block * c), alpha, beta});
  g.dispatch(std::move(n));
  return y;
}

// P_{k+1} = alpha_k L~ P_k + beta_k P_{k-1} (k >= 1); P_1 = L~ P_0 is alpha_0 = 1.
float recurrence_alpha(GraphPolynomial kind, int k) {
  if (k == 0) return 1.0f;
  return kind == GraphPolynomial::Legendre ? float(2 * k + 1) / float(k + 1) : 2.0f;
}
float recurrence_beta(GraphPolynomial kind, int k) {
  return kind == GraphPolynomial::Legendre ? -float(k) / float(k + 1) : -1.0f;
}

}  // namespace

const char* graph_polynomial_name(GraphPolynomial kind) {
  return kind == GraphPolynomial::Legendre ? "legendre" : "chebyshev";
}

Tensor cosine_adjacency(Tensor x, float eps) {
  const char* op = "cosine_adjacency";
  Graph& g = graph_of(op, {x});
  require_f32(op, x);
  if (x.rank() < 2 || x.dim(-1) < 1 || x.dim(-2) < 1)
    fail("{}: node features '{}' must be [..., N, C], has shape {}", op, x.name(), shape_str(x.shape()));
  if (!(eps >= 0.0f) || !std::isfinite(eps)) fail("{}: eps must be finite and non-negative, is {}", op, eps);
  Shape a_shape = x.shape();
  a_shape.back() = x.dim(-2);
  if (uint64_t(numel(a_shape)) > std::numeric_limits<uint32_t>::max())
    fail("{}: the adjacency of '{}' {} would have more elements than 32-bit indexing allows", op, x.name(),
         shape_str(x.shape()));
  Tensor xn = normalize_rows(op, x);
  Tensor s = matmul(xn, xn, false, true);  // cosine similarities
  Tensor a = g.temporary(op, s.shape());
  Node n = make_node(op, "graph/adjacency_clamp", {in(s), out(a)}, grid_1d(a.numel(), 256));
  n.set_push(ClampPush{uint32_t(a.numel()), eps});
  g.dispatch(std::move(n));
  // d a / d s is 1 where s > 0: the ReLU derivative of s.
  g.record(op, {s}, {a},
           [s, a](const GradList& ga) -> GradList { return {activation_backward(ga[0], s, a, Activation::ReLU)}; });
  return a;
}

Tensor normalized_laplacian(Tensor a) {
  const char* op = "normalized_laplacian";
  graph_of(op, {a});
  require_square(op, "adjacency", a);
  return laplacian_of(op, a, 1.0f, 1.0f);
}

Tensor rescaled_normalized_laplacian(Tensor a, float lambda_max) {
  const char* op = "rescaled_normalized_laplacian";
  graph_of(op, {a});
  require_square(op, "adjacency", a);
  require_lambda_max(op, lambda_max);
  float c1 = 2.0f / lambda_max;
  return laplacian_of(op, a, c1 - 1.0f, c1);
}

Tensor rescaled_laplacian(Tensor l, float lambda_max) {
  const char* op = "rescaled_laplacian";
  Graph& g = graph_of(op, {l});
  int64_t n = require_square(op, "laplacian", l);
  require_lambda_max(op, lambda_max);
  float alpha = 2.0f / lambda_max;
  Tensor y = g.temporary(op, l.shape());
  Node node = make_node(op, "graph/identity_affine", {in(l), out(y)}, grid_matrices(op, l));
  node.set_push(MatrixPush{uint32_t(n), alpha, -1.0f});
  g.dispatch(std::move(node));
  g.record(op, {l}, {y}, [alpha](const GradList& gy) -> GradList { return {scale(gy[0], alpha)}; });
  return y;
}

Tensor graph_poly_basis(Tensor lt, Tensor x, int order, GraphPolynomial kind) {
  const char* op = "graph_poly_basis";
  Graph& g = graph_of(op, {lt, x});
  int64_t n = require_square(op, "rescaled laplacian", lt);
  if (!x.valid()) fail("{}: the node signal is not a valid tensor", op);
  require_f32(op, x);
  if (order < 0) fail("{}: order must be at least 0, is {}", op, order);
  if (x.rank() < 2 || x.dim(-2) != n)
    fail("{}: signal '{}' {} must be [..., N, C] with N = {} (the nodes of laplacian '{}' {})", op, x.name(),
         shape_str(x.shape()), n, lt.name(), shape_str(lt.shape()));
  if (lt.rank() > 2) {
    Shape lb = lt.shape(), xb = x.shape();  // the batch dimensions
    lb.resize(lb.size() - 2);
    xb.resize(xb.size() - 2);
    if (lb != xb)
      fail("{}: laplacian '{}' {} and signal '{}' {} have different batch dimensions", op, lt.name(),
           shape_str(lt.shape()), x.name(), shape_str(x.shape()));
  }
  int64_t c = x.dim(-1);
  Shape stacked_shape = x.shape();
  stacked_shape.back() = (order + 1) * c;
  if (uint64_t(numel(stacked_shape)) > std::numeric_limits<uint32_t>::max())
    fail("{}: the basis of '{}' {} at order {} has more elements than 32-bit indexing allows", op, x.name(),
         shape_str(x.shape()), order);
  if (order == 0) return x;

  // The forward runs on views without gradients (the products and recurrence steps record nothing); one rule
  // below differentiates the whole recurrence.
  auto detach = [&g](Tensor t) { return g.view(t, t.shape()); };
  Tensor ltd = detach(lt);
  Tensor stacked = g.temporary(op, stacked_shape);
  std::vector<Tensor> p = {detach(x), matmul(ltd, detach(x))};
  basis_step(p[0], Tensor(), 1.0f, 0.0f, stacked, 0, false);
  basis_step(p[1], Tensor(), 1.0f, 0.0f, stacked, 1, false);
  for (int k = 1; k < order; ++k)
    p.push_back(basis_step(matmul(ltd, p[size_t(k)]), p[size_t(k) - 1], recurrence_alpha(kind, k),
                           recurrence_beta(kind, k), stacked, k + 1, k + 1 < order));

  g.record(op, {lt, x}, {stacked}, [lt, x, ltd, stacked, order, kind, c](const GradList& gs) -> GradList {
    Graph& g = lt.graph();
    const std::string name = "graph_poly_basis_backward";
    Tensor grad = gs[0];
    Shape block = x.shape(), u_shape = x.shape();
    u_shape.back() = order * c;
    bool want_lt = lt.requires_grad(), want_x = x.requires_grad();
    Tensor u = want_lt ? g.temporary(name + ".u", u_shape) : Tensor();
    // dP_k for k = order .. 0 (dP_0 only when x needs it), each from dP_{k+1} and dP_{k+2}.
    std::vector<Tensor> dp(size_t(order) + 1);
    for (int k = order; k >= (want_x ? 0 : 1); --k) {
      bool has_h = k < order, has_d2 = k + 2 <= order, write_u = want_lt && k >= 1;
      Tensor h = has_h ? matmul(ltd, dp[size_t(k) + 1], true, false) : Tensor();
      Tensor d = g.temporary(name, block);
      Node n = make_node(
          name, "graph/basis_backward",
          {in(grad), in(has_h ? h : grad), in(has_d2 ? dp[size_t(k) + 2] : grad), out(d), out(write_u ? u : d)},
          grid_rows(d.numel() / c, c), {uint32_t(has_h), uint32_t(has_d2), uint32_t(write_u)});
      struct {
        uint32_t rows, c, g_stride, g_offset, u_stride, u_offset;
        float alpha, beta, u_scale;
      } push{uint32_t(d.numel() / c),
             uint32_t(c),
             uint32_t((order + 1) * c),
             uint32_t(k * c),
             uint32_t(order * c),
             uint32_t(k >= 1 ? (k - 1) * c : 0),
             has_h ? recurrence_alpha(kind, k) : 0.0f,
             has_d2 ? recurrence_beta(kind, k + 1) : 0.0f,
             k >= 1 ? recurrence_alpha(kind, k - 1) : 0.0f};
      n.set_push(push);
      g.dispatch(std::move(n));
      dp[size_t(k)] = d;
    }
    Tensor dlt;
    if (want_lt) {
      // dL~ = sum_k alpha_k dP_{k+1} P_k^T = U [P_0 | .. | P_{K-1}]^T: one GEMM over K C.
      Tensor v = slice(g.view(stacked, stacked.shape()), -1, 0, order * c);
      dlt = matmul(u, v, false, true);
      if (lt.rank() == 2 && dlt.rank() > 2) dlt = sum_to(dlt, lt.shape());
    }
    return {dlt, want_x ? dp[0] : Tensor()};
  });
  return stacked;
}

Tensor graph_poly_conv(Tensor lt, Tensor x, Tensor weight, Tensor bias, GraphPolynomial kind) {
  const char* op = "graph_poly_conv";
  graph_of(op, {lt, x, weight, bias});
  if (!weight.valid() || !x.valid()) fail("{}: the signal and the weight must be valid tensors", op);
  require_f32(op, weight);
  if (weight.rank() != 3 || weight.dim(0) < 1)
    fail("{}: weight '{}' must be [K + 1, C_in, C_out], has shape {}", op, weight.name(), shape_str(weight.shape()));
  int64_t c_in = weight.dim(1), c_out = weight.dim(2);
  if (x.rank() < 1 || x.dim(-1) != c_in)
    fail("{}: signal '{}' {} has {} channels, weight '{}' {} expects {}", op, x.name(), shape_str(x.shape()),
         x.rank() ? x.dim(-1) : 0, weight.name(), shape_str(weight.shape()), c_in);
  if (bias.valid()) {
    require_f32(op, bias);
    if (bias.shape() != Shape{c_out})
      fail("{}: bias '{}' {} must be [{}] for weight '{}' {}", op, bias.name(), shape_str(bias.shape()), c_out,
           weight.name(), shape_str(weight.shape()));
  }
  int order = int(weight.dim(0)) - 1;
  // [P_0 X | P_1 X | ... | P_K X] [K + 1, C_in, C_out] as one GEMM: row k C_in + c of the flattened weight is
  // W_k[c], which is where channel c of P_k X sits in the stacked basis.
  Tensor stacked = graph_poly_basis(lt, x, order, kind);
  Tensor y = matmul(stacked, reshape(weight, {(order + 1) * c_in, c_out}));
  return bias.valid() ? add(y, bias) : y;
}

}  // namespace vkp
