#include "layers/ops/loss.h"

#include <algorithm>
#include <cmath>

#include "layers/ops/op_support.h"
#include "layers/ops/reduce.h"

namespace vkp {

using namespace ops;

namespace {

// Matches LOSS_* in shaders/loss/loss_fn.glsl.
enum class LossKind : uint32_t { Mse = 0, L1 = 1, SmoothL1 = 2 };

struct PartialPush {
  uint32_t count, parts;
  float beta, scale;
};
struct BackwardPush {
  uint32_t count;
  float beta, scale;
};

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

// How many partial sums the first pass writes: enough invocations (CPU profile) or workgroups (GPU profile)
// to occupy the device, few enough that summing them is a single cheap dispatch. One partial is the loss.
int64_t partial_count(const Graph& g, int64_t count) {
  int64_t per_part = gpu_profile(g) ? 1024 : 32;
  return std::clamp<int64_t>(ceil_div(count, per_part), 1, 1024);
}

// grad = scale * dloss * loss'(pred - target); scale is 1/n for pred, -1/n for target.
Tensor loss_backward(const char* op, LossKind kind, Tensor dloss, Tensor pred, Tensor target, float beta,
                     float scale) {
  Graph& g = pred.graph();
  std::string name = std::string(op) + "_backward";
  Tensor grad = g.temporary(name, pred.shape());
  Node n = make_node(name, "loss/backward", {in(pred), in(target), in(dloss), out(grad)}, grid_1d(pred.numel(), 256),
                     {uint32_t(kind)});
  n.set_push(BackwardPush{uint32_t(pred.numel()), beta, scale});
  g.dispatch(std::move(n));
  return grad;
}

Tensor pointwise_loss(const char* op, LossKind kind, Tensor pred, Tensor target, float beta) {
  Graph& g = graph_of(op, {pred, target});
  if (!pred.valid() || !target.valid()) fail("{}: pred and target must both be valid tensors", op);
  require_f32(op, pred);
  require_f32(op, target);
  if (pred.shape() != target.shape())
    fail("{}: pred '{}' has shape {} but target '{}' has shape {}; they must be equal", op, pred.name(),
         shape_str(pred.shape()), target.name(), shape_str(target.shape()));

  int64_t count = pred.numel();
  float inv_count = float(1.0 / double(count));
  int64_t parts = partial_count(g, count);
  Tensor partial = g.temporary(parts == 1 ? std::string(op) : std::string(op) + ".partial", {parts});
  std::vector<Binding> b = {in(pred), in(target), out(partial)};
  Node n = gpu_profile(g) ? make_node(op, "loss/partial_sums_subgroup", std::move(b), grid_1d(parts, 1), {uint32_t(kind)})
                          : make_node(op, "loss/partial_sums", std::move(b), grid_1d(parts, 64), {uint32_t(kind)});
  n.set_push(PartialPush{uint32_t(count), uint32_t(parts), beta, inv_count});
  g.dispatch(std::move(n));
  // The partials require no gradient, so sum() records nothing: the tape entry below covers the whole loss.
  Tensor loss = parts == 1 ? partial : sum(partial);

  g.record(op, {pred, target}, {loss}, [=](const GradList& gy) -> GradList {
    auto grad_of = [&](const Tensor& wrt, float scale) {
      return wrt.requires_grad() ? loss_backward(op, kind, gy[0], pred, target, beta, scale) : Tensor();
    };
    return {grad_of(pred, inv_count), grad_of(target, -inv_count)};
  });
  return loss;
}

}  // namespace

Tensor mse_loss(Tensor pred, Tensor target) { return pointwise_loss("mse_loss", LossKind::Mse, pred, target, 0.0f); }
Tensor l1_loss(Tensor pred, Tensor target) { return pointwise_loss("l1_loss", LossKind::L1, pred, target, 0.0f); }

Tensor smooth_l1_loss(Tensor pred, Tensor target, float beta) {
  if (!(beta >= 0.0f) || !std::isfinite(beta)) fail("smooth_l1_loss: beta must be finite and non-negative, is {}", beta);
  return pointwise_loss("smooth_l1_loss", LossKind::SmoothL1, pred, target, beta);
}

}  // namespace vkp
