#include "layers/ops/norm.h"

#include <cmath>
#include <utility>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

struct ForwardPush {
  uint32_t rows, cols;
  float eps;
};
struct RowsPush {
  uint32_t rows, cols;
};

void check_affine(const char* what, const Tensor& t, const Tensor& x) {
  if (!t.valid()) return;
  require_f32("layer_norm", t);
  int64_t c = x.dim(-1);
  if (t.shape() != Shape{c})
    fail("layer_norm: {} '{}' has shape {}, expected [{}] (the last axis of '{}' of shape {})", what, t.name(),
         shape_str(t.shape()), c, x.name(), shape_str(x.shape()));
}

// The row statistics the forward saved.
struct Saved {
  Tensor x, gamma, mean, rstd;
  int64_t rows, cols;
};

// Second derivatives are not provided: no trainer here needs them.
Tensor layer_norm_dx(const Saved& s, Tensor dy) {
  Graph& g = s.x.graph();
  Tensor dx = g.temporary("layer_norm_backward", s.x.shape());
  bool has_gamma = s.gamma.valid();
  // Without gamma the kernel never reads its gamma binding; x stands in so every binding is a real buffer.
  std::vector<Binding> b = {in(dy), in(s.x), in(has_gamma ? s.gamma : s.x), in(s.mean), in(s.rstd), out(dx)};
  Node n = gpu_profile(g) ? make_node("layer_norm_backward", "norm/layer_norm_backward_subgroup", std::move(b),
                                      grid_1d(s.rows, 1), {uint32_t(has_gamma), row_workgroup_size(s.cols)})
                          : make_node("layer_norm_backward", "norm/layer_norm_backward", std::move(b),
                                      grid_1d(s.rows, 64), {uint32_t(has_gamma)});
  n.set_push(RowsPush{uint32_t(s.rows), uint32_t(s.cols)});
  read_as_texels(g, n, {0, 1, 2, 3, 4});
  g.dispatch(std::move(n));
  return dx;
}

// dgamma and dbeta together: both are column sums over the same rows, so one pass reads dy once.
std::pair<Tensor, Tensor> layer_norm_affine_grad(const Saved& s, Tensor dy) {
  Graph& g = s.x.graph();
  Tensor dgamma = g.temporary("layer_norm_backward.gamma", {s.cols});
  Tensor dbeta = g.temporary("layer_norm_backward.beta", {s.cols});
  std::vector<Binding> b = {in(dy), in(s.x), in(s.mean), in(s.rstd), out(dgamma), out(dbeta)};
  Node n = gpu_profile(g) ? make_node("layer_norm_backward", "norm/affine_grad_tiled", std::move(b), grid_1d(s.cols, 32))
                          : make_node("layer_norm_backward", "norm/affine_grad", std::move(b), grid_1d(s.cols, 64));
  n.set_push(RowsPush{uint32_t(s.rows), uint32_t(s.cols)});
  read_as_texels(g, n, {0, 1, 2, 3});
  g.dispatch(std::move(n));
  return {dgamma, dbeta};
}

}  // namespace

Tensor layer_norm(Tensor x, Tensor gamma, Tensor beta, float eps) {
  const char* op = "layer_norm";
  Graph& g = graph_of(op, {x, gamma, beta});
  if (!x.valid()) fail("layer_norm: the input is not a valid tensor");
  require_f32(op, x);
  normalize_axis(op, x, -1);  // rejects rank 0
  check_affine("gamma", gamma, x);
  check_affine("beta", beta, x);
  if (!(eps >= 0.0f) || !std::isfinite(eps)) fail("layer_norm: eps must be finite and non-negative, is {}", eps);

  int64_t cols = x.dim(-1), rows = x.numel() / cols;
  Tensor y = g.temporary(op, x.shape());
  Tensor mean = g.temporary("layer_norm.mean", {rows});
  Tensor rstd = g.temporary("layer_norm.rstd", {rows});
  bool has_gamma = gamma.valid(), has_beta = beta.valid();
  // A missing gamma or beta is never read by the kernel; x stands in so every binding is a real buffer.
  std::vector<Binding> b = {in(x), in(has_gamma ? gamma : x), in(has_beta ? beta : x), out(y), out(mean), out(rstd)};
  Node n = gpu_profile(g) ? make_node(op, "norm/layer_norm_subgroup", std::move(b), grid_1d(rows, 1),
                                      {uint32_t(has_gamma), uint32_t(has_beta), row_workgroup_size(cols)})
                          : make_node(op, "norm/layer_norm", std::move(b), grid_1d(rows, 64),
                                      {uint32_t(has_gamma), uint32_t(has_beta)});
  n.set_push(ForwardPush{uint32_t(rows), uint32_t(cols), eps});
  read_as_texels(g, n, {0, 1, 2});
  g.dispatch(std::move(n));

  Saved saved{x, gamma, mean, rstd, rows, cols};
  g.record(op, {x, gamma, beta}, {y}, [saved, beta](const GradList& gy) -> GradList {
    GradList grads(3);
    if (saved.x.requires_grad()) grads[0] = layer_norm_dx(saved, gy[0]);
    bool want_gamma = saved.gamma.valid() && saved.gamma.requires_grad();
    bool want_beta = beta.valid() && beta.requires_grad();
    if (want_gamma || want_beta) {
      auto [dgamma, dbeta] = layer_norm_affine_grad(saved, gy[0]);
      if (want_gamma) grads[1] = dgamma;
      if (want_beta) grads[2] = dbeta;
    }
    return grads;
  });
  return y;
}

}  // namespace vkp
