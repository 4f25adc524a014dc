#pragma once
// Optimizers appended to a captured graph after g.backward(loss). Values, gradients and every optimizer
// state buffer share the ParameterStore's layout, so a parameter group is a few contiguous float ranges and
// each range is updated by ONE fused kernel (value, state and the gradient read in a single pass).
// Optional global-norm gradient clipping runs first, as torch.nn.utils.clip_grad_norm_ does; the kernels
// scale the gradient as they read it, so ParameterStore::grads() keeps the unclipped values.
// State buffers are the store's, named "<kind>.<PyTorch state name>" ("adam.exp_avg", "sgd.momentum_buffer").
//
// The command buffer is recorded once, so what changes between runs (learning rate, the step count t of the
// bias corrections) lives in a small host-refilled input: set_lr() takes effect at the next run, and every
// run of the compiled step advances steps() by one.
//
//   g.backward(loss);
//   Optimizer opt(g, {.kind = OptimizerKind::AdamW, .lr = 3e-4, .clip_grad_norm = 1.0});
//   CompiledStep step = g.compile();
//   step.run();  // forward, backward, clipping, update
//   float norm = step.read_scalar(opt.grad_norm());
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "runtime/tensor.h"

namespace vkp {

class Graph;

enum class OptimizerKind { SGD, Adam, AdamW, NAdam, Adadelta };
const char* optimizer_name(OptimizerKind kind);          // "sgd", "adam", "adamw", "nadam", "adadelta"
OptimizerKind parse_optimizer(const std::string& name);  // the inverse; an Error lists the choices

// Parameters (by name) that share a learning rate and weight decay.
struct ParamGroup {
  std::vector<std::string> parameters;
  std::optional<double> lr;            // unset: the optimizer's
  std::optional<double> weight_decay;  // unset: the optimizer's
};

struct OptimizerConfig {
  OptimizerKind kind = OptimizerKind::Adam;
  // Unset: PyTorch's default for `kind`. lr 1e-3 (NAdam 2e-3, Adadelta 1.0); weight decay 0 (AdamW 1e-2);
  // eps 1e-8 (Adadelta 1e-6).
  std::optional<double> lr;
  std::optional<double> weight_decay;
  std::optional<double> eps;
  // SGD
  double momentum = 0.0;
  double dampening = 0.0;
  bool nesterov = false;
  // Adam, AdamW, NAdam
  double beta1 = 0.9;
  double beta2 = 0.999;
  // NAdam
  double momentum_decay = 4e-3;
  bool decoupled_weight_decay = false;  // AdamW-style decay instead of L2 in the gradient
  // Adadelta
  double rho = 0.9;

  // Empty: one group of every parameter that gets a gradient from the graph. Parameters in no group are
  // left alone; a parameter may be in one group only.
  std::vector<ParamGroup> groups;
  // > 0: scale all gradients by min(1, max_norm / (global L2 norm + 1e-6)) before the update.
  double clip_grad_norm = 0.0;
  // Largest range one dispatch binds; 0: the device's maxStorageBufferRange. Rounded down to the storage
  // alignment (at least one alignment unit). Tests set it tiny to exercise the split.
  uint64_t max_chunk_bytes = 0;
};

class Optimizer {
 public:
  // Appends the update (and clipping) nodes to `graph`, which must be a captured graph whose backward()
  // already ran. A fresh optimizer zeroes its state over its groups' ranges.
  Optimizer(Graph& graph, OptimizerConfig config);
  // The same update appended to a second graph over the same ParameterStore (e.g. a step for a smaller last
  // batch): it shares `other`'s state, learning rates and step counter, so the two steps may alternate.
  Optimizer(Graph& graph, const Optimizer& other);
  ~Optimizer();
  Optimizer(Optimizer&&) noexcept;
  Optimizer& operator=(Optimizer&&) noexcept;

  OptimizerKind kind() const;
  const OptimizerConfig& config() const;  // defaults resolved
  size_t group_count() const;

  double lr() const;  // group 0's
  double group_lr(size_t group) const;
  void set_lr(double lr);  // every group, from the next run on
  void set_group_lr(size_t group, double lr);

  // Runs so far (all steps sharing this optimizer); the next run uses t = steps() + 1.
  uint64_t steps() const;
  void set_steps(uint64_t steps);  // when resuming from a checkpoint

  // The global gradient norm before clipping, and the factor applied (1-element, retained: read them with
  // CompiledStep::read_scalar after a run). Invalid tensors without clip_grad_norm.
  Tensor grad_norm() const;
  Tensor clip_factor() const;
  // Update dispatches appended to this graph (one per contiguous range and chunk), the norm's not counted.
  size_t dispatches() const;

  struct Shared;  // host side: hyperparameters, step counter; shared between graphs

 private:
  void build(Graph& graph, bool fresh);

  std::shared_ptr<Shared> shared_;
  Tensor grad_norm_, clip_factor_;
  size_t dispatches_ = 0;
};

// One class per kind, for call sites that name the algorithm: `Adam adam(g, {.lr = 3e-4});`.
// config.kind is set by the class.
template <OptimizerKind K>
class OptimizerOf : public Optimizer {
 public:
  explicit OptimizerOf(Graph& graph, OptimizerConfig config = {}) : Optimizer(graph, with_kind(std::move(config))) {}

 private:
  static OptimizerConfig with_kind(OptimizerConfig config) {
    config.kind = K;
    return config;
  }
};
using SGD = OptimizerOf<OptimizerKind::SGD>;
using Adam = OptimizerOf<OptimizerKind::Adam>;
using AdamW = OptimizerOf<OptimizerKind::AdamW>;
using NAdam = OptimizerOf<OptimizerKind::NAdam>;
using Adadelta = OptimizerOf<OptimizerKind::Adadelta>;

}  // namespace vkp
