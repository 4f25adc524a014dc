#include "layers/optimizers.h"

#include <algorithm>
#include <cctype>
#include <cmath>

#include "layers/ops/op_support.h"

namespace vkp {

using namespace ops;

namespace {

constexpr uint32_t kLocalSize = 256;
constexpr uint32_t kNormItems = 16;  // floats per invocation in the norm's first pass
constexpr uint32_t kNormSpan = kLocalSize * kNormItems;
constexpr size_t kHyperStride = 8;  // floats of the host-refilled input per group (see the shaders)

struct SgdPush {
  uint32_t count, hyper_base;
  float weight_decay;
};
// The (1 - beta) style factors are computed in double here, as PyTorch's Python scalars are: 1 - 0.999f in
// float is off by 1.3e-5 relative, which shows in the updates.
struct MomentumPush {
  uint32_t count, hyper_base;
  float weight_decay, momentum, one_minus_dampening;
};
struct AdamPush {
  uint32_t count, hyper_base;
  float weight_decay, beta1, beta2, eps, one_minus_beta1, one_minus_beta2;
};
struct AdadeltaPush {
  uint32_t count, hyper_base;
  float weight_decay, rho, eps, one_minus_rho;
};
struct PartialPush {
  uint32_t count, groups, out_base;
};
struct FactorPush {
  uint32_t count;
  float max_norm;
};

const OptimizerKind kKinds[] = {OptimizerKind::SGD, OptimizerKind::Adam, OptimizerKind::AdamW, OptimizerKind::NAdam,
                                OptimizerKind::Adadelta};

// One contiguous float range of the store, updated by one dispatch.
struct Chunk {
  size_t group;
  uint64_t begin, count;  // floats
  bool run_end;           // the last chunk of a run of entries: the store's padding follows it
  // Adam on CPU devices updates whole blocks of 8 floats (BLOCK8 in shaders/optim/adam.comp): a chunk that
  // starts on a block and ends on one or at its run's end (the store pads every entry to whole blocks, and the
  // padding's zeros stay zeros), bound with its last block whole.
  bool blocks(const Graph& g, OptimizerKind kind) const {
    return (kind == OptimizerKind::Adam || kind == OptimizerKind::AdamW) && begin % 8 == 0 &&
           (count % 8 == 0 || run_end) && elementwise_blocks(g, int64_t(align_up(count, 8)));
  }
  uint64_t bound_count(const Graph& g, OptimizerKind kind) const { return blocks(g, kind) ? align_up(count, 8) : count; }
};

// The per-parameter state buffers of each kind, named as PyTorch names them in optimizer.state.
std::vector<std::string> state_slots(const OptimizerConfig& c) {
  switch (c.kind) {
    case OptimizerKind::SGD:
      return c.momentum != 0.0 ? std::vector<std::string>{"momentum_buffer"} : std::vector<std::string>{};
    case OptimizerKind::Adam:
    case OptimizerKind::AdamW:
    case OptimizerKind::NAdam: return {"exp_avg", "exp_avg_sq"};
    case OptimizerKind::Adadelta: return {"square_avg", "acc_delta"};
  }
  return {};
}

OptimizerConfig resolve(OptimizerConfig c) {
  const char* name = optimizer_name(c.kind);
  if (!c.lr) c.lr = c.kind == OptimizerKind::NAdam ? 2e-3 : c.kind == OptimizerKind::Adadelta ? 1.0 : 1e-3;
  if (!c.weight_decay) c.weight_decay = c.kind == OptimizerKind::AdamW ? 1e-2 : 0.0;
  if (!c.eps) c.eps = c.kind == OptimizerKind::Adadelta ? 1e-6 : 1e-8;
  if (*c.lr < 0) fail("{}: learning rate {} is negative", name, *c.lr);
  if (*c.weight_decay < 0) fail("{}: weight decay {} is negative", name, *c.weight_decay);
  if (*c.eps < 0) fail("{}: eps {} is negative", name, *c.eps);
  if (c.momentum < 0) fail("{}: momentum {} is negative", name, c.momentum);
  if (c.nesterov && (c.momentum <= 0 || c.dampening != 0))
    fail("{}: Nesterov momentum needs momentum > 0 and zero dampening (momentum {}, dampening {})", name, c.momentum,
         c.dampening);
  if (c.beta1 < 0 || c.beta1 >= 1 || c.beta2 < 0 || c.beta2 >= 1)
    fail("{}: betas ({}, {}) must lie in [0, 1)", name, c.beta1, c.beta2);
  if (c.rho < 0 || c.rho > 1) fail("{}: rho {} must lie in [0, 1]", name, c.rho);
  if (c.momentum_decay < 0) fail("{}: momentum decay {} is negative", name, c.momentum_decay);
  if (c.clip_grad_norm < 0) fail("{}: clip_grad_norm {} is negative", name, c.clip_grad_norm);
  for (const ParamGroup& group : c.groups) {
    if (group.lr && *group.lr < 0) fail("{}: a group's learning rate {} is negative", name, *group.lr);
    if (group.weight_decay && *group.weight_decay < 0)
      fail("{}: a group's weight decay {} is negative", name, *group.weight_decay);
  }
  return c;
}

// NAdam's momentum schedule: mu_t = beta1 (1 - 0.5 * 0.96^(t psi)).
double nadam_mu(const OptimizerConfig& c, uint64_t t) {
  return c.beta1 * (1.0 - 0.5 * std::pow(0.96, double(t) * c.momentum_decay));
}

// A tensor over floats [begin, begin + count) of `buffer`. Its `parameter` stays -1: a range may span
// several parameters.
Tensor bind_range(Graph& g, const std::string& name, TensorRole role, DeviceBuffer& buffer, uint64_t begin,
                  uint64_t count) {
  return g.bind(name, {int64_t(count)}, role, {&buffer, begin * 4, count * 4});
}

}  // namespace

const char* optimizer_name(OptimizerKind kind) {
  switch (kind) {
    case OptimizerKind::SGD: return "sgd";
    case OptimizerKind::Adam: return "adam";
    case OptimizerKind::AdamW: return "adamw";
    case OptimizerKind::NAdam: return "nadam";
    case OptimizerKind::Adadelta: return "adadelta";
  }
  return "?";
}

OptimizerKind parse_optimizer(const std::string& name) {
  std::string lower = name;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
  std::string choices;
  for (OptimizerKind k : kKinds) {
    if (lower == optimizer_name(k)) return k;
    choices += (choices.empty() ? "" : ", ") + std::string(optimizer_name(k));
  }
  fail("unknown optimizer '{}' (choose one of {})", name, choices);
}

struct Optimizer::Shared {
  OptimizerConfig config;  // resolved
  const ParameterStore* store = nullptr;
  std::vector<std::vector<int>> entries;  // per group: store entry indices, ascending
  std::vector<double> lr, weight_decay;   // per group
  uint64_t steps = 0;
  double mu_product = 1.0;  // NAdam: prod of mu_i for i <= steps

  // Called by CompiledStep::run before every replay: advances the step and writes each group's factors.
  void fill(float* out) {
    const OptimizerConfig& c = config;
    uint64_t t = ++steps;
    double bc1 = 1.0 - std::pow(c.beta1, double(t));
    double bc2 = 1.0 - std::pow(c.beta2, double(t));
    double mu = 0, mu_next = 0;
    if (c.kind == OptimizerKind::NAdam) {
      mu = nadam_mu(c, t);
      mu_next = nadam_mu(c, t + 1);
      mu_product *= mu;
    }
    for (size_t gi = 0; gi < lr.size(); ++gi) {
      float* h = out + gi * kHyperStride;
      double a = lr[gi];
      h[0] = float(a);
      switch (c.kind) {
        case OptimizerKind::SGD: h[1] = t == 1 ? 1.0f : 0.0f; break;
        case OptimizerKind::Adam:
        case OptimizerKind::AdamW:
          h[1] = float(a / bc1);
          h[2] = float(std::sqrt(bc2));
          h[3] = float(1.0 - a * weight_decay[gi]);
          break;
        case OptimizerKind::NAdam:
          h[1] = float(bc2);
          h[2] = float(a * (1.0 - mu) / (1.0 - mu_product));
          h[3] = float(a * mu_next / (1.0 - mu_product * mu_next));
          h[4] = float(1.0 - a * weight_decay[gi]);
          break;
        case OptimizerKind::Adadelta: break;
      }
    }
  }
};

Optimizer::Optimizer(Graph& graph, OptimizerConfig config) : shared_(std::make_shared<Shared>()) {
  shared_->config = resolve(std::move(config));
  build(graph, true);
}

Optimizer::Optimizer(Graph& graph, const Optimizer& other) : shared_(other.shared_) { build(graph, false); }

Optimizer::~Optimizer() = default;
Optimizer::Optimizer(Optimizer&&) noexcept = default;
Optimizer& Optimizer::operator=(Optimizer&&) noexcept = default;

namespace {

// The parameter groups of a new optimizer: every parameter with a gradient as one group, or the config's groups
// (each parameter in one group at most), with their learning rates and weight decays.
void assign_groups(Optimizer::Shared& s, const ParameterStore& store, const std::vector<bool>& has_grad,
                   const std::string& name) {
  const OptimizerConfig& c = s.config;
  const auto& entries = store.entries();
  if (c.groups.empty()) {
    s.entries.emplace_back();
    for (size_t i = 0; i < entries.size(); ++i)
      if (has_grad[i]) s.entries.back().push_back(int(i));
    if (s.entries.back().empty())
      fail("{}: no parameter gets a gradient; call backward(loss) on the graph before appending the optimizer", name);
    s.lr.push_back(*c.lr);
    s.weight_decay.push_back(*c.weight_decay);
  }
  std::vector<int> group_of(entries.size(), -1);
  for (size_t gi = 0; gi < c.groups.size(); ++gi) {
    const ParamGroup& group = c.groups[gi];
    if (group.parameters.empty()) fail("{}: parameter group {} names no parameter", name, gi);
    std::vector<int> indices;
    for (const std::string& p : group.parameters) {
      int index = store.find(p);
      if (index < 0) fail("{}: parameter group {} names '{}', which is not a parameter of the model", name, gi, p);
      if (group_of[size_t(index)] >= 0)
        fail("{}: parameter '{}' is in groups {} and {}; a parameter may be in one group only", name, p,
             group_of[size_t(index)], gi);
      group_of[size_t(index)] = int(gi);
      indices.push_back(index);
    }
    std::sort(indices.begin(), indices.end());
    s.entries.push_back(std::move(indices));
    s.lr.push_back(group.lr.value_or(*c.lr));
    s.weight_decay.push_back(group.weight_decay.value_or(*c.weight_decay));
  }
}

// Neighbouring entries are contiguous (with zero padding between them, which stays zero: only Adam's block kernel
// updates it, with zero gradients), so each run of consecutive indices is one float range; ranges are split where
// one binding would be too large.
std::vector<Chunk> chunk_ranges(const Optimizer::Shared& s, const ParameterStore& store, uint64_t chunk_floats) {
  const auto& entries = store.entries();
  std::vector<Chunk> chunks;
  for (size_t gi = 0; gi < s.entries.size(); ++gi) {
    const std::vector<int>& idx = s.entries[gi];
    for (size_t k = 0; k < idx.size();) {
      size_t last = k;
      while (last + 1 < idx.size() && idx[last + 1] == idx[last] + 1) ++last;
      uint64_t begin = entries[size_t(idx[k])].offset;
      uint64_t end = entries[size_t(idx[last])].offset + uint64_t(entries[size_t(idx[last])].numel);
      for (uint64_t b = begin; b < end; b += chunk_floats)
        chunks.push_back({gi, b, std::min(chunk_floats, end - b), b + chunk_floats >= end});
      k = last + 1;
    }
  }
  return chunks;
}

// The store's state buffers outlive optimizers; a new one starts from zero over its own ranges only (another
// optimizer of this kind may own other parameters of the same store). Written piecewise: bounded host memory.
void zero_state(const std::vector<Chunk>& chunks, const std::vector<DeviceBuffer*>& state) {
  const std::vector<float> zeros(size_t(1) << 20, 0.0f);
  for (const Chunk& ch : chunks)
    for (uint64_t at = ch.begin; at < ch.begin + ch.count; at += zeros.size()) {
      uint64_t n = std::min<uint64_t>(zeros.size(), ch.begin + ch.count - at);
      for (DeviceBuffer* buffer : state) buffer->write(at * 4, zeros.data(), n * 4);
    }
}

// The update kernel of one chunk: `b` binds the values, the gradients, the state slots, the hyperparameters and
// the clipping factor.
Node update_node(const Graph& g, const OptimizerConfig& c, const std::string& name, const std::vector<Binding>& b,
                 const Chunk& ch, float wd) {
  const uint32_t count = uint32_t(ch.count), base = uint32_t(ch.group * kHyperStride);
  const AdamPush adam_push{
      count, base, wd, float(c.beta1), float(c.beta2), float(*c.eps), float(1.0 - c.beta1), float(1.0 - c.beta2)};
  Node n;
  switch (c.kind) {
    case OptimizerKind::SGD:
      if (c.momentum == 0.0) {
        n = make_node(name, "optim/sgd", b, grid_1d(count, kLocalSize));
        n.set_push(SgdPush{count, base, wd});
      } else {
        n = make_node(name, "optim/sgd_momentum", b, grid_1d(count, kLocalSize), {uint32_t(c.nesterov)});
        n.set_push(MomentumPush{count, base, wd, float(c.momentum), float(1.0 - c.dampening)});
      }
      break;
    case OptimizerKind::Adam:
    case OptimizerKind::AdamW:
      if (ch.blocks(g, c.kind)) {
        AdamPush blocks = adam_push;
        blocks.count = uint32_t(align_up(ch.count, 8));
        n = make_node(name, "optim/adam", b, grid_1d(blocks.count / 8, kLocalSize),
                      {uint32_t(c.kind == OptimizerKind::AdamW), 1});
        n.set_push(blocks);
      } else {
        n = make_node(name, "optim/adam", b, grid_1d(count, kLocalSize), {uint32_t(c.kind == OptimizerKind::AdamW), 0});
        n.set_push(adam_push);
      }
      break;
    case OptimizerKind::NAdam:
      n = make_node(name, "optim/nadam", b, grid_1d(count, kLocalSize), {uint32_t(c.decoupled_weight_decay)});
      n.set_push(adam_push);
      break;
    case OptimizerKind::Adadelta:
      n = make_node(name, "optim/adadelta", b, grid_1d(count, kLocalSize));
      n.set_push(AdadeltaPush{count, base, wd, float(c.rho), float(*c.eps), float(1.0 - c.rho)});
      break;
  }
  return n;
}

}  // namespace

void Optimizer::build(Graph& g, bool fresh) {
  Shared& s = *shared_;
  const OptimizerConfig& c = s.config;
  const std::string name = optimizer_name(c.kind);
  if (g.eager()) fail("{}: optimizers update a compiled step's parameters; use a captured graph", name);
  ParameterStore& store = g.parameters();
  if (!store.materialized()) fail("{}: call backward(loss) on the graph before appending the optimizer", name);
  g.mark_gradients_complete();  // a data-parallel step averages the gradients here
  if (!fresh && s.store != &store)
    fail("{}: an optimizer can be shared only between graphs over the same ParameterStore", name);
  s.store = &store;

  const auto& entries = store.entries();
  std::vector<bool> has_grad(entries.size(), false);
  for (Tensor p : g.parameter_tensors())
    if (g.has_parameter_grad(p)) has_grad[size_t(g.info(p).parameter)] = true;

  if (fresh) assign_groups(s, store, has_grad, name);
  for (size_t gi = 0; gi < s.entries.size(); ++gi)
    for (int index : s.entries[gi])
      if (!has_grad[size_t(index)])
        fail(
            "{}: parameter '{}' (group {}) gets no gradient from this graph; call backward(loss) first, or leave it "
            "out of the groups",
            name, entries[size_t(index)].name, gi);

  // Each binding at most the device's storage-buffer range (or the config's chunk size).
  const uint64_t align = storage_alignment(g.device());
  uint64_t limit = g.device().profile().max_storage_buffer_range;
  if (c.max_chunk_bytes) limit = std::min(limit, c.max_chunk_bytes);
  const std::vector<Chunk> chunks = chunk_ranges(s, store, std::max<uint64_t>(align, limit / align * align) / 4);

  const std::vector<std::string> slots = state_slots(c);
  std::vector<DeviceBuffer*> state;
  for (const std::string& slot : slots) state.push_back(&store.state(name + "." + slot));
  if (fresh && !state.empty()) zero_state(chunks, state);

  struct ChunkTensors {
    Tensor value, grad;
    std::vector<Tensor> state;
  };
  std::vector<ChunkTensors> bound;
  for (const Chunk& ch : chunks) {
    std::string label = fmt::format("{}[{}:{}]", name, ch.begin, ch.begin + ch.count);
    ChunkTensors t;
    const uint64_t count = ch.bound_count(g, c.kind);
    t.value = bind_range(g, label + ".param", TensorRole::State, store.values(), ch.begin, count);
    t.grad = bind_range(g, label + ".grad", TensorRole::Gradient, store.grads(), ch.begin, count);
    for (size_t k = 0; k < slots.size(); ++k)
      t.state.push_back(bind_range(g, label + "." + slots[k], TensorRole::State, *state[k], ch.begin, count));
    bound.push_back(std::move(t));
  }

  Tensor factor;
  if (c.clip_grad_norm > 0) {
    // Two passes: partial sums of squares per workgroup over every range, then one workgroup reduces them.
    uint32_t partials = 0;
    for (const Chunk& ch : chunks) partials += uint32_t((ch.count + kNormSpan - 1) / kNormSpan);
    Tensor partial = g.temporary("grad_norm.partials", {int64_t(partials)});
    uint32_t out_base = 0;
    for (size_t k = 0; k < chunks.size(); ++k) {
      uint32_t groups = uint32_t((chunks[k].count + kNormSpan - 1) / kNormSpan);
      Node n = make_node("clip_grad_norm", "optim/sumsq_partial", {in(bound[k].grad), out(partial)},
                         grid_1d(int64_t(groups), 1), {kNormItems});
      n.set_push(PartialPush{uint32_t(chunks[k].count), groups, out_base});
      g.dispatch(std::move(n));
      out_base += groups;
    }
    grad_norm_ = g.temporary("grad_norm", {1});
    factor = g.temporary("clip_factor", {1});
    Node n = make_node("clip_grad_norm", "optim/clip_factor", {in(partial), out(grad_norm_), out(factor)}, {1, 1, 1});
    n.set_push(FactorPush{partials, float(c.clip_grad_norm)});
    g.dispatch(std::move(n));
    g.retain(grad_norm_);
    g.retain(factor);
    clip_factor_ = factor;
  } else {
    factor = g.constant(name + ".no_clip", {1}, {1.0f});
  }

  std::shared_ptr<Shared> host = shared_;
  Tensor hyper = g.host_input(name + ".hyper", {int64_t(s.entries.size() * kHyperStride)}, DType::F32,
                              [host](void* dst) { host->fill(static_cast<float*>(dst)); });

  for (size_t k = 0; k < chunks.size(); ++k) {
    const Chunk& ch = chunks[k];
    const ChunkTensors& t = bound[k];
    std::vector<Binding> b = {inout(t.value), in(t.grad)};
    for (const Tensor& st : t.state) b.push_back(inout(st));
    b.push_back(in(hyper));
    b.push_back(in(factor));
    g.dispatch(update_node(g, c, name, b, ch, float(s.weight_decay[ch.group])));
  }
  dispatches_ = chunks.size();
}

OptimizerKind Optimizer::kind() const { return shared_->config.kind; }
const OptimizerConfig& Optimizer::config() const { return shared_->config; }
size_t Optimizer::group_count() const { return shared_->lr.size(); }

double Optimizer::lr() const { return shared_->lr.at(0); }

double Optimizer::group_lr(size_t group) const {
  if (group >= shared_->lr.size())
    fail("{}: no parameter group {} (there are {})", optimizer_name(kind()), group, group_count());
  return shared_->lr[group];
}

void Optimizer::set_lr(double lr) {
  for (size_t gi = 0; gi < group_count(); ++gi) set_group_lr(gi, lr);
}

void Optimizer::set_group_lr(size_t group, double lr) {
  group_lr(group);  // range check
  if (!(lr >= 0)) fail("{}: learning rate {} is not a non-negative number", optimizer_name(kind()), lr);
  shared_->lr[group] = lr;
}

uint64_t Optimizer::steps() const { return shared_->steps; }

void Optimizer::set_steps(uint64_t steps) {
  Shared& s = *shared_;
  s.steps = steps;
  s.mu_product = 1.0;
  if (s.config.kind == OptimizerKind::NAdam)
    for (uint64_t t = 1; t <= steps; ++t) s.mu_product *= nadam_mu(s.config, t);
}

Tensor Optimizer::grad_norm() const { return grad_norm_; }
Tensor Optimizer::clip_factor() const { return clip_factor_; }
size_t Optimizer::dispatches() const { return dispatches_; }

}  // namespace vkp
