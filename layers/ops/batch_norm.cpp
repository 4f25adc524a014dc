#include "layers/ops/batch_norm.h"

#include <cmath>
#include <limits>
#include <tuple>
#include <utility>

#include "layers/ops/op_support.h"
#include "runtime/distributed.h"

namespace vkp {

using namespace ops;

namespace {

constexpr const char* kOp = "batch_norm2d";

struct StatsPush {
  uint32_t n, c, hw;
  float eps, momentum;
};
struct ChannelPush {
  uint32_t n, c, hw;
  float eps;
};
struct ElementPush {
  uint32_t count, c, hw;
  float eps;
};
struct SyncPush {
  uint32_t c;
  float eps, momentum, count;
};

// What the backward reads: the input and the statistics it was normalized with, either the batch's (mean and
// 1/sqrt(var + eps)) or the running ones (mean and var; the kernels add eps themselves). With a fused ReLU and
// no residual, `relu_out` is the output the kernels mask the incoming gradient by.
struct Saved {
  Tensor x, gamma, mean, stat;
  bool batch_stats = false;
  int64_t n = 0, c = 0, hw = 0;
  float eps = 0;
  Tensor relu_out;
  bool sync = false;  // SyncBatchNorm: the statistics and the backward's sums averaged across the ranks
};

void check_per_channel(const char* what, const Tensor& t, const Tensor& x) {
  if (!t.valid()) return;
  require_f32(kOp, t);
  if (t.shape() != Shape{x.dim(1)})
    fail("{}: {} '{}' has shape {}, input '{}' has {} channels (shape {})", kOp, what, t.name(), shape_str(t.shape()),
         x.name(), x.dim(1), shape_str(x.shape()));
}

// dgamma = sum of dy * xhat and dbeta = sum of dy per channel, over N, H and W. In Train mode the input gradient
// needs both sums too.
std::pair<Tensor, Tensor> channel_grad_sums(const Saved& s, Tensor dy) {
  Graph& g = s.x.graph();
  Tensor dgamma = g.temporary("batch_norm2d_backward.gamma", {s.c});
  Tensor dbeta = g.temporary("batch_norm2d_backward.beta", {s.c});
  const bool mask = s.relu_out.valid();
  std::vector<Binding> b = {in(dy),         in(s.x),         in(s.mean), in(s.stat), out(dgamma),
                            out(dbeta),     in(mask ? s.relu_out : dy)};
  uint32_t running = uint32_t(!s.batch_stats);
  Node n = gpu_profile(g) ? make_node("batch_norm2d_backward", "batch_norm/backward_reduce_subgroup", std::move(b),
                                      grid_1d(s.c, 1), {running, row_workgroup_size(s.n * s.hw), uint32_t(mask)})
                          : make_node("batch_norm2d_backward", "batch_norm/backward_reduce", std::move(b),
                                      grid_1d(s.c, 8), {running, uint32_t(mask)});
  read_as_texels(g, n, {0, 1, 6});
  n.set_push(ChannelPush{uint32_t(s.n), uint32_t(s.c), uint32_t(s.hw), s.eps});
  g.dispatch(std::move(n));
  return {dgamma, dbeta};
}

// Train: dx = rstd * gamma * (dy - mean(dy) - xhat * mean(dy * xhat)), the means per channel; Eval and Frozen
// (constant statistics): dx = dy * gamma / sqrt(running_var + eps). Second derivatives are not provided.
Tensor input_grad(const Saved& s, Tensor dy, Tensor sum_dy_xhat, Tensor sum_dy) {
  Graph& g = s.x.graph();
  Tensor dx = g.temporary("batch_norm2d_backward", s.x.shape());
  bool has_gamma = s.gamma.valid();
  // Placeholders (never read) keep every binding a real buffer: x for a missing gamma, dy for the sums in Eval.
  std::vector<Binding> b = {in(dy),
                            in(s.x),
                            in(has_gamma ? s.gamma : s.x),
                            in(s.mean),
                            in(s.stat),
                            in(s.batch_stats ? sum_dy_xhat : dy),
                            in(s.batch_stats ? sum_dy : dy),
                            out(dx),
                            in(s.relu_out.valid() ? s.relu_out : dy)};
  Node n = make_node("batch_norm2d_backward", "batch_norm/backward_input", std::move(b),
                     grid_1d(elementwise_invocations(g, s.x.numel()), 256),
                     {uint32_t(has_gamma), uint32_t(s.batch_stats), uint32_t(s.relu_out.valid()),
                      uint32_t(elementwise_blocks(g, s.x.numel()))});
  read_as_texels(g, n, {0, 1, 2, 3, 4, 5, 6, 8});
  n.set_push(ElementPush{uint32_t(s.x.numel()), uint32_t(s.c), uint32_t(s.hw), s.eps});
  g.dispatch(std::move(n));
  return dx;
}

// This rank's statistics (saved.mean, saved.stat) become the global batch's, averaged across the ranks in two steps
// (see shaders/batch_norm/sync_stats.comp), and the running statistics are updated from those.
void sync_statistics(const Saved& s, Tensor running_mean, Tensor running_var, float momentum) {
  Graph& g = s.x.graph();
  Tensor global_mean = g.temporary("batch_norm2d.global_mean", {s.c});
  Tensor var = g.temporary("batch_norm2d.var", {s.c});
  const float count = float(s.n * s.hw) * float(World::get().size());
  auto phase = [&](uint32_t p) {
    Node n = make_node(kOp, "batch_norm/sync_stats",
                       {inout(s.mean), inout(s.stat), inout(global_mean), inout(var), inout(running_mean),
                        inout(running_var)},
                       grid_1d(s.c, 64), {p});
    n.set_push(SyncPush{uint32_t(s.c), s.eps, momentum, count});
    g.dispatch(std::move(n));
  };
  phase(0);
  g.average_across_ranks({global_mean});
  phase(1);
  g.average_across_ranks({var});
  phase(2);
}

}  // namespace

const char* batch_norm_mode_name(BatchNormMode mode) {
  switch (mode) {
    case BatchNormMode::Train: return "train";
    case BatchNormMode::Eval: return "eval";
    case BatchNormMode::Frozen: return "frozen";
  }
  return "?";
}

Tensor batch_norm2d(Tensor x, Tensor gamma, Tensor beta, Tensor running_mean, Tensor running_var, BatchNormMode mode,
                    float momentum, float eps) {
  return batch_norm2d(x, gamma, beta, running_mean, running_var, mode, momentum, eps, Activation::None);
}

Tensor batch_norm2d(Tensor x, Tensor gamma, Tensor beta, Tensor running_mean, Tensor running_var, BatchNormMode mode,
                    float momentum, float eps, Activation act, Tensor residual) {
  Graph& g = graph_of(kOp, {x, gamma, beta, running_mean, running_var, residual});
  if (!x.valid()) fail("{}: the input is not a valid tensor", kOp);
  require_f32(kOp, x);
  if (x.rank() != 4) fail("{}: input '{}' must be [N, C, H, W], has shape {}", kOp, x.name(), shape_str(x.shape()));
  if (!running_mean.valid() || !running_var.valid())
    fail("{}: running_mean and running_var are required (input '{}' of shape {})", kOp, x.name(), shape_str(x.shape()));
  check_per_channel("gamma", gamma, x);
  check_per_channel("beta", beta, x);
  check_per_channel("running_mean", running_mean, x);
  check_per_channel("running_var", running_var, x);
  if (running_mean == running_var)
    fail("{}: running_mean and running_var are the same tensor '{}'", kOp, running_mean.name());
  if (!(eps >= 0.0f) || !std::isfinite(eps)) fail("{}: eps must be finite and non-negative, is {}", kOp, eps);
  if (!(momentum >= 0.0f && momentum <= 1.0f)) fail("{}: momentum must be in [0, 1], is {}", kOp, momentum);
  if (act != Activation::None && act != Activation::ReLU)
    fail("{}: the fused activation must be none or relu, is {} (input '{}')", kOp, activation_name(act), x.name());
  if (residual.valid()) {
    require_f32(kOp, residual);
    if (residual.shape() != x.shape())
      fail("{}: residual '{}' has shape {}, input '{}' has {}", kOp, residual.name(), shape_str(residual.shape()),
           x.name(), shape_str(x.shape()));
  }
  if (uint64_t(x.numel()) > std::numeric_limits<uint32_t>::max())
    fail("{}: input '{}' of shape {} has more elements than 32-bit indexing allows", kOp, x.name(),
         shape_str(x.shape()));

  const Shape s = x.shape();
  const int64_t n = s[0], c = s[1], hw = s[2] * s[3];
  const bool train = mode == BatchNormMode::Train;
  if (train && n * hw < 2)
    fail("{}: training needs more than one value per channel; input '{}' has shape {}", kOp, x.name(), shape_str(s));

  Saved saved{x, gamma, running_mean, running_var, train, n, c, hw, eps};
  saved.sync = train && g.sync_batch_norm && World::get().distributed();
  if (train) {
    saved.mean = g.temporary("batch_norm2d.mean", {c});
    saved.stat = g.temporary("batch_norm2d.rstd", {c});
    std::vector<Binding> b = {in(x), inout(running_mean), inout(running_var), out(saved.mean), out(saved.stat)};
    Node stats = gpu_profile(g) ? make_node("batch_norm2d", "batch_norm/stats_subgroup", std::move(b), grid_1d(c, 1),
                                            {row_workgroup_size(n * hw)})
                                : make_node("batch_norm2d", "batch_norm/stats", std::move(b), grid_1d(c, 8));
    read_as_texels(g, stats, {0});
    // SyncBatchNorm updates the running statistics once, from the global batch's (below).
    stats.set_push(StatsPush{uint32_t(n), uint32_t(c), uint32_t(hw), eps, saved.sync ? 0.0f : momentum});
    g.dispatch(std::move(stats));
    if (saved.sync) sync_statistics(saved, running_mean, running_var, momentum);
  }

  Tensor y = g.temporary(kOp, s);
  bool has_gamma = gamma.valid(), has_beta = beta.valid();
  const bool relu = act == Activation::ReLU, has_residual = residual.valid();
  // A missing gamma, beta or residual is never read by the kernel; x stands in so every binding is a real buffer.
  std::vector<Binding> b = {in(x),           in(has_gamma ? gamma : x), in(has_beta ? beta : x),
                            in(saved.mean),  in(saved.stat),            out(y),
                            in(has_residual ? residual : x)};
  Node norm = make_node(kOp, "batch_norm/normalize", std::move(b), grid_1d(elementwise_invocations(g, x.numel()), 256),
                        {uint32_t(has_gamma), uint32_t(has_beta), uint32_t(!train), uint32_t(has_residual),
                         uint32_t(relu), uint32_t(elementwise_blocks(g, x.numel()))});
  read_as_texels(g, norm, {0, 1, 2, 3, 4, 6});
  norm.set_push(ElementPush{uint32_t(x.numel()), uint32_t(c), uint32_t(hw), eps});
  g.dispatch(std::move(norm));

  // The gradient reaching BN's own kernels: masked by the ReLU inside them, unless the residual needs the masked
  // gradient as well (then it is computed once, as its own op).
  if (relu && !has_residual) saved.relu_out = y;
  auto bn_grad = [relu, has_residual, y](Tensor dy) {
    return relu && has_residual ? activation_backward(dy, y, y, Activation::ReLU) : dy;
  };
  if (mode == BatchNormMode::Frozen) {
    // Only x (and the residual) are inputs of the recorded op: gamma and beta stay constants even when they are
    // parameters.
    g.record(kOp, {x, residual}, {y}, [saved, residual, bn_grad](const GradList& gy) -> GradList {
      Tensor dz = bn_grad(gy[0]);
      return {saved.x.requires_grad() ? input_grad(saved, dz, Tensor(), Tensor()) : Tensor(),
              residual.valid() && residual.requires_grad() ? dz : Tensor()};
    });
    return y;
  }
  g.record(kOp, {x, gamma, beta, residual}, {y}, [saved, beta, residual, bn_grad](const GradList& gy) -> GradList {
    GradList grads(4);
    Tensor dz = bn_grad(gy[0]);
    bool want_x = saved.x.requires_grad();
    bool want_gamma = saved.gamma.valid() && saved.gamma.requires_grad();
    bool want_beta = beta.valid() && beta.requires_grad();
    Tensor sum_dy_xhat, sum_dy;
    if (want_gamma || want_beta || (want_x && saved.batch_stats))
      std::tie(sum_dy_xhat, sum_dy) = channel_grad_sums(saved, dz);
    // SyncBatchNorm: the input gradient needs the sums over the global batch. Their mean over the ranks divided by
    // this rank's count is the global sum over the global count, and as gamma's and beta's gradients the means are
    // what the gradient all-reduce would make of the ranks' own sums anyway.
    if (saved.sync && sum_dy.valid()) saved.x.graph().average_across_ranks({sum_dy_xhat, sum_dy});
    if (want_x) grads[0] = input_grad(saved, dz, sum_dy_xhat, sum_dy);
    if (want_gamma) grads[1] = sum_dy_xhat;
    if (want_beta) grads[2] = sum_dy;
    if (residual.valid() && residual.requires_grad()) grads[3] = dz;
    return grads;
  });
  return y;
}

BatchNorm2d::BatchNorm2d(Graph& g, const std::string& name, int64_t channels, float momentum_, float eps_)
    : momentum(momentum_), eps(eps_) {
  weight = g.parameter(name + ".weight", {channels}, Init::constant(1.0));
  bias = g.parameter(name + ".bias", {channels}, Init::zeros());
  running_mean = g.parameter(name + ".running_mean", {channels}, Init::zeros());
  running_var = g.parameter(name + ".running_var", {channels}, Init::constant(1.0));
  // Buffers, not trained: without requires_grad no gradient reaches them and optimizers skip them.
  g.info(running_mean).requires_grad = false;
  g.info(running_var).requires_grad = false;
}

Tensor BatchNorm2d::operator()(Tensor x) const { return (*this)(x, Activation::None); }

Tensor BatchNorm2d::operator()(Tensor x, BatchNormMode mode) const {
  return batch_norm2d(x, weight, bias, running_mean, running_var, mode, momentum, eps);
}

Tensor BatchNorm2d::operator()(Tensor x, Activation act, Tensor residual) const {
  BatchNormMode mode =
      frozen ? BatchNormMode::Frozen : (x.valid() && x.graph().training ? BatchNormMode::Train : BatchNormMode::Eval);
  return batch_norm2d(x, weight, bias, running_mean, running_var, mode, momentum, eps, act, residual);
}

FoldedConv fold_conv_bn(const std::vector<float>& conv_weight, const std::vector<float>& conv_bias,
                        const std::vector<float>& gamma, const std::vector<float>& beta,
                        const std::vector<float>& running_mean, const std::vector<float>& running_var, float eps) {
  const size_t c = gamma.size();
  if (c == 0) fail("fold_conv_bn: gamma is empty");
  for (auto [what, v] : {std::pair{"beta", &beta}, {"running_mean", &running_mean}, {"running_var", &running_var}})
    if (v->size() != c)
      fail("fold_conv_bn: {} has {} values, gamma has {} (one per output channel)", what, v->size(), c);
  if (!conv_bias.empty() && conv_bias.size() != c)
    fail("fold_conv_bn: the convolution bias has {} values, gamma has {} (one per output channel)", conv_bias.size(),
         c);
  if (conv_weight.empty() || conv_weight.size() % c != 0)
    fail("fold_conv_bn: the convolution weight has {} values, not a multiple of the {} output channels",
         conv_weight.size(), c);
  const size_t per_channel = conv_weight.size() / c;
  FoldedConv folded{std::vector<float>(conv_weight.size()), std::vector<float>(c)};
  for (size_t o = 0; o < c; ++o) {
    if (!(double(running_var[o]) + eps > 0.0))
      fail("fold_conv_bn: running_var[{}] + eps = {} is not positive", o, double(running_var[o]) + eps);
    double factor = double(gamma[o]) / std::sqrt(double(running_var[o]) + double(eps));
    for (size_t k = 0; k < per_channel; ++k)
      folded.weight[o * per_channel + k] = float(double(conv_weight[o * per_channel + k]) * factor);
    double b = conv_bias.empty() ? 0.0 : double(conv_bias[o]);
    folded.bias[o] = float((b - double(running_mean[o])) * factor + double(beta[o]));
  }
  return folded;
}

}  // namespace vkp
