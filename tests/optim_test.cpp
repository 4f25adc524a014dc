// Optimizers and gradient clipping against float64 references of PyTorch's update rules. The loss
// sum_k sum(c_k * p_k * p_k) has the closed-form gradient 2 c_k p_k, so the reference needs no autograd.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/optimizers.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp {
namespace {

using Values = std::vector<double>;

struct ParamSpec {
  std::string name;
  Shape shape;
};
// Odd sizes, so the store pads between them and the ranges' padding is exercised.
const std::vector<ParamSpec> kParams = {{"a", {7}}, {"b", {13, 3}}, {"c", {5}}};

std::vector<float> initial_values(size_t k) {
  std::vector<float> v = test::random_floats(size_t(numel(kParams[k].shape)), 10 + k, -1.5, 1.5);
  for (float& x : v)
    if (std::abs(x) < 0.3f) x += x < 0 ? -0.4f : 0.4f;  // keep gradients away from 0
  return v;
}

std::vector<float> coefficients(size_t k) {
  return test::random_floats(size_t(numel(kParams[k].shape)), 20 + k, 0.2, 1.0);
}

// Declares the parameters in `g` (values fixed by the test), builds the loss and runs backward.
void build_loss(Graph& g) {
  Tensor loss;
  for (size_t k = 0; k < kParams.size(); ++k) {
    const ParamSpec& s = kParams[k];
    Tensor p = g.parameter(s.name, s.shape, Init::from(initial_values(k)));
    Tensor term = sum(mul(mul(p, p), g.constant(s.name + ".c", s.shape, coefficients(k))));
    loss = k == 0 ? term : add(loss, term);
  }
  g.backward(loss);
}

// One group of the reference: learning rate, weight decay, members (indices into kParams).
struct RefGroup {
  double lr = 0, weight_decay = 0;
  std::vector<size_t> members;
};

// The float64 reference, following torch.optim's single-tensor implementations and clip_grad_norm_.
class Reference {
 public:
  Reference(const OptimizerConfig& c, std::vector<RefGroup> groups) : c_(c), groups_(std::move(groups)) {
    for (size_t k = 0; k < kParams.size(); ++k) {
      std::vector<float> v = initial_values(k), co = coefficients(k);
      p_.emplace_back(v.begin(), v.end());
      coeff_.emplace_back(co.begin(), co.end());
      s1_.emplace_back(v.size(), 0.0);
      s2_.emplace_back(v.size(), 0.0);
    }
  }

  std::vector<RefGroup>& groups() { return groups_; }
  const Values& values(size_t k) const { return p_[k]; }
  void set_values(size_t k, const std::vector<float>& v) { p_[k].assign(v.begin(), v.end()); }
  double norm() const { return norm_; }

  void step() {
    ++t_;
    std::vector<Values> grad(p_.size());
    double sumsq = 0;
    for (const RefGroup& group : groups_)
      for (size_t k : group.members) {
        grad[k].resize(p_[k].size());
        for (size_t i = 0; i < p_[k].size(); ++i) {
          grad[k][i] = 2.0 * coeff_[k][i] * p_[k][i];
          sumsq += grad[k][i] * grad[k][i];
        }
      }
    norm_ = std::sqrt(sumsq);
    double clip = c_.clip_grad_norm > 0 ? std::min(1.0, c_.clip_grad_norm / (norm_ + 1e-6)) : 1.0;
    const double b1 = c_.beta1, b2 = c_.beta2, eps = *c_.eps, t = double(t_);
    double mu = 0, mu_next = 0;
    if (c_.kind == OptimizerKind::NAdam) {
      mu = b1 * (1.0 - 0.5 * std::pow(0.96, t * c_.momentum_decay));
      mu_next = b1 * (1.0 - 0.5 * std::pow(0.96, (t + 1) * c_.momentum_decay));
      mu_product_ *= mu;
    }
    for (const RefGroup& group : groups_)
      for (size_t k : group.members)
        for (size_t i = 0; i < p_[k].size(); ++i) {
          double& p = p_[k][i];
          double& s1 = s1_[k][i];
          double& s2 = s2_[k][i];
          double g = grad[k][i] * clip;
          const double lr = group.lr, wd = group.weight_decay;
          switch (c_.kind) {
            case OptimizerKind::SGD: {
              double d = g + wd * p;
              if (c_.momentum != 0) {
                s1 = t_ == 1 ? d : c_.momentum * s1 + (1 - c_.dampening) * d;
                d = c_.nesterov ? d + c_.momentum * s1 : s1;
              }
              p -= lr * d;
              break;
            }
            case OptimizerKind::Adam:
            case OptimizerKind::AdamW: {
              if (c_.kind == OptimizerKind::AdamW)
                p *= 1 - lr * wd;
              else
                g += wd * p;
              s1 += (g - s1) * (1 - b1);
              s2 = b2 * s2 + (1 - b2) * g * g;
              double bc1 = 1 - std::pow(b1, t), bc2 = 1 - std::pow(b2, t);
              p -= lr / bc1 * s1 / (std::sqrt(s2) / std::sqrt(bc2) + eps);
              break;
            }
            case OptimizerKind::NAdam: {
              if (c_.decoupled_weight_decay)
                p *= 1 - lr * wd;
              else
                g += wd * p;
              s1 += (g - s1) * (1 - b1);
              s2 = b2 * s2 + (1 - b2) * g * g;
              double denom = std::sqrt(s2 / (1 - std::pow(b2, t))) + eps;
              p += -lr * (1 - mu) / (1 - mu_product_) * g / denom;
              p += -lr * mu_next / (1 - mu_product_ * mu_next) * s1 / denom;
              break;
            }
            case OptimizerKind::Adadelta: {
              g += wd * p;
              s1 = c_.rho * s1 + (1 - c_.rho) * g * g;
              double delta = std::sqrt(s2 + eps) / std::sqrt(s1 + eps) * g;
              s2 = c_.rho * s2 + (1 - c_.rho) * delta * delta;
              p -= lr * delta;
              break;
            }
          }
        }
  }

 private:
  OptimizerConfig c_;
  std::vector<RefGroup> groups_;
  std::vector<Values> p_, coeff_, s1_, s2_;
  int t_ = 0;
  double mu_product_ = 1.0;
  double norm_ = 0;
};

RefGroup all_params(double lr, double wd) { return {lr, wd, {0, 1, 2}}; }

void expect_values(const ParameterStore& store, const Reference& ref, int run) {
  for (size_t k = 0; k < kParams.size(); ++k) {
    std::vector<float> got = store.read_values(store.find(kParams[k].name));
    const Values& want = ref.values(k);
    ASSERT_EQ(got.size(), want.size());
    double worst = 0;
    size_t at = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      double err = std::abs(double(got[i]) - want[i]) / std::max(1.0, std::abs(want[i]));
      if (err > worst) worst = err, at = i;
    }
    EXPECT_LE(worst, 1e-5) << "run " << run << ", parameter '" << kParams[k].name << "' element " << at << ": got "
                           << got[at] << ", want " << want[at];
  }
}

// Runs the compiled step `runs` times and compares every parameter (and the clipped norm) to the reference
// after each run. `before(run, optimizer, reference)` may change learning rates on both sides.
using BeforeRun = std::function<void(int, Optimizer&, Reference&)>;
void check(const OptimizerConfig& config, const std::vector<RefGroup>& groups, int runs = 5, BeforeRun before = {},
           size_t expect_dispatches = 0) {
  auto store = std::make_shared<ParameterStore>(3);
  Graph g(test::device(), Graph::Mode::Capture, store);
  build_loss(g);
  Optimizer opt(g, config);
  if (expect_dispatches) {
    EXPECT_EQ(opt.dispatches(), expect_dispatches);
  }
  EXPECT_EQ(opt.grad_norm().valid(), config.clip_grad_norm > 0);
  CompiledStep step = g.compile();
  Reference ref(opt.config(), groups);
  for (int run = 0; run < runs; ++run) {
    if (before) before(run, opt, ref);
    step.run();
    ref.step();
    EXPECT_EQ(opt.steps(), uint64_t(run + 1));
    if (config.clip_grad_norm > 0) {
      double norm = step.read_scalar(opt.grad_norm());
      EXPECT_NEAR(norm, ref.norm(), 1e-5 * ref.norm()) << "run " << run;
      EXPECT_NEAR(step.read_scalar(opt.clip_factor()), std::min(1.0, config.clip_grad_norm / (ref.norm() + 1e-6)), 1e-6)
          << "run " << run;
    }
    expect_values(*store, ref, run);
    if (testing::Test::HasFailure()) return;
  }
}

TEST(Optim, SgdPlain) { check({.kind = OptimizerKind::SGD, .lr = 0.1}, {all_params(0.1, 0)}); }

TEST(Optim, SgdWeightDecay) {
  check({.kind = OptimizerKind::SGD, .lr = 0.05, .weight_decay = 0.1}, {all_params(0.05, 0.1)});
}

TEST(Optim, SgdMomentumWithDampening) {
  check({.kind = OptimizerKind::SGD, .lr = 0.05, .weight_decay = 0.01, .momentum = 0.9, .dampening = 0.2},
        {all_params(0.05, 0.01)});
}

TEST(Optim, SgdNesterov) {
  check({.kind = OptimizerKind::SGD, .lr = 0.05, .weight_decay = 0.01, .momentum = 0.9, .nesterov = true},
        {all_params(0.05, 0.01)});
}

TEST(Optim, Adam) { check({.kind = OptimizerKind::Adam, .lr = 0.05, .eps = 1e-8}, {all_params(0.05, 0)}); }

TEST(Optim, AdamL2WeightDecay) {
  check({.kind = OptimizerKind::Adam, .lr = 0.05, .weight_decay = 0.1, .eps = 1e-8, .beta1 = 0.8, .beta2 = 0.99},
        {all_params(0.05, 0.1)});
}

TEST(Optim, AdamWDecoupledWeightDecay) {
  check({.kind = OptimizerKind::AdamW, .lr = 0.05, .weight_decay = 0.1, .eps = 1e-8}, {all_params(0.05, 0.1)});
}

TEST(Optim, NAdam) { check({.kind = OptimizerKind::NAdam, .lr = 0.05, .eps = 1e-8}, {all_params(0.05, 0)}); }

TEST(Optim, NAdamWeightDecayCoupledAndDecoupled) {
  check({.kind = OptimizerKind::NAdam, .lr = 0.05, .weight_decay = 0.1, .eps = 1e-8, .momentum_decay = 0.05},
        {all_params(0.05, 0.1)});
  check({.kind = OptimizerKind::NAdam, .lr = 0.05, .weight_decay = 0.1, .eps = 1e-8, .decoupled_weight_decay = true},
        {all_params(0.05, 0.1)});
}

TEST(Optim, Adadelta) {
  check({.kind = OptimizerKind::Adadelta, .lr = 1.0, .weight_decay = 0.01, .eps = 1e-6, .rho = 0.9},
        {all_params(1.0, 0.01)});
}

TEST(Optim, DefaultsFollowPyTorch) {
  struct Want {
    OptimizerKind kind;
    double lr, wd, eps;
  };
  for (Want w : {Want{OptimizerKind::SGD, 1e-3, 0, 1e-8}, Want{OptimizerKind::Adam, 1e-3, 0, 1e-8},
                 Want{OptimizerKind::AdamW, 1e-3, 1e-2, 1e-8}, Want{OptimizerKind::NAdam, 2e-3, 0, 1e-8},
                 Want{OptimizerKind::Adadelta, 1.0, 0, 1e-6}}) {
    Graph g(test::device());
    build_loss(g);
    Optimizer opt(g, {.kind = w.kind});
    EXPECT_EQ(*opt.config().lr, w.lr) << optimizer_name(w.kind);
    EXPECT_EQ(*opt.config().weight_decay, w.wd) << optimizer_name(w.kind);
    EXPECT_EQ(*opt.config().eps, w.eps) << optimizer_name(w.kind);
    EXPECT_EQ(opt.config().momentum_decay, 4e-3);
    EXPECT_EQ(parse_optimizer(optimizer_name(w.kind)), w.kind);
  }
  Graph g(test::device());
  build_loss(g);
  Adam adam(g, {.lr = 3e-4f});  // the per-kind class sets the kind
  EXPECT_EQ(adam.kind(), OptimizerKind::Adam);
  EXPECT_NEAR(adam.lr(), 3e-4, 1e-10);
}

// Group 0 = {a, c} is not contiguous in the store (b lies between): two dispatches; group 1 = {b}: one.
TEST(Optim, GroupsWithTheirOwnLrAndWeightDecay) {
  OptimizerConfig c{.kind = OptimizerKind::Adam, .lr = 0.01, .weight_decay = 0.02, .eps = 1e-8};
  c.groups = {{.parameters = {"c", "a"}, .lr = 0.1, .weight_decay = 0.05}, {.parameters = {"b"}}};
  check(c, {{0.1, 0.05, {0, 2}}, {0.01, 0.02, {1}}}, 5, {}, 3);
}

// A group of neighbouring parameters is one range (one dispatch); parameters in no group stay untouched.
TEST(Optim, ContiguousGroupIsOneDispatchAndOthersStayPut) {
  OptimizerConfig c{.kind = OptimizerKind::SGD, .lr = 0.1, .momentum = 0.5};
  c.groups = {{.parameters = {"c", "b"}}};
  check(c, {{0.1, 0, {1, 2}}}, 5, {}, 1);
}

TEST(Optim, SetLrBetweenRuns) {
  const double lrs[] = {0.1, 0.05, 0.2, 0.0, 0.1};
  auto schedule = [&](int run, Optimizer& opt, Reference& ref) {
    opt.set_lr(lrs[run]);
    EXPECT_EQ(opt.lr(), lrs[run]);
    for (RefGroup& group : ref.groups()) group.lr = lrs[run];
  };
  check({.kind = OptimizerKind::SGD, .lr = 1.0, .momentum = 0.9}, {all_params(1.0, 0)}, 5, schedule);
  check({.kind = OptimizerKind::AdamW, .lr = 1.0, .weight_decay = 0.1, .eps = 1e-8}, {all_params(1.0, 0.1)}, 5,
        schedule);

  // One group at a time.
  OptimizerConfig c{.kind = OptimizerKind::NAdam, .lr = 0.01, .eps = 1e-8};
  c.groups = {{.parameters = {"a", "b"}}, {.parameters = {"c"}}};
  check(c, {{0.01, 0, {0, 1}}, {0.01, 0, {2}}}, 5, [&](int run, Optimizer& opt, Reference& ref) {
    opt.set_group_lr(1, lrs[run]);
    ref.groups()[1].lr = lrs[run];
    EXPECT_EQ(opt.group_lr(0), 0.01);
  });
}

// max_norm below the gradients' norm: every update uses the clipped gradient; above it: the factor is 1.
TEST(Clip, GlobalNormClipsTheUpdate) {
  check({.kind = OptimizerKind::SGD, .lr = 0.05, .momentum = 0.9, .clip_grad_norm = 0.5}, {all_params(0.05, 0)});
  check({.kind = OptimizerKind::Adam, .lr = 0.05, .weight_decay = 0.1, .eps = 1e-8, .clip_grad_norm = 0.5},
        {all_params(0.05, 0.1)});
  check({.kind = OptimizerKind::Adadelta, .lr = 1.0, .eps = 1e-6, .clip_grad_norm = 1e3}, {all_params(1.0, 0)});
}

// Only the groups' gradients enter the norm.
TEST(Clip, NormCoversTheOptimizedParameters) {
  OptimizerConfig c{.kind = OptimizerKind::SGD, .lr = 0.1, .clip_grad_norm = 0.3};
  c.groups = {{.parameters = {"a"}}, {.parameters = {"c"}, .lr = 0.05}};
  check(c, {{0.1, 0, {0}}, {0.05, 0, {2}}});
}

// A 16-byte limit per binding: every range splits into 4-float chunks (the norm's partial sums too).
TEST(Optim, ChunkedDispatchMatchesReference) {
  const uint64_t align = storage_alignment(*test::device());
  OptimizerConfig c{.kind = OptimizerKind::Adam, .lr = 0.05, .eps = 1e-8, .clip_grad_norm = 0.5, .max_chunk_bytes = 16};
  c.groups = {{.parameters = {"a"}}, {.parameters = {"b", "c"}, .lr = 0.02}};
  // a in one range; b and c neighbours: one range of b's padded length plus c's.
  auto padded = [&](int64_t n) { return size_t((n * 4 + align - 1) / align * align / 4); };
  size_t floats_bc = padded(39) + 5;
  size_t chunk_floats = size_t(align / 4);
  size_t expect = (7 + chunk_floats - 1) / chunk_floats + (floats_bc + chunk_floats - 1) / chunk_floats;
  ASSERT_GT(expect, 3u);
  check(c, {{0.05, 0, {0}}, {0.02, 0, {1, 2}}}, 5, {}, expect);
}

// A second graph over the same store (a smaller last batch, say) continues the same optimizer.
TEST(Optim, SharedBetweenGraphs) {
  auto store = std::make_shared<ParameterStore>(3);
  Graph g1(test::device(), Graph::Mode::Capture, store), g2(test::device(), Graph::Mode::Capture, store);
  build_loss(g1);
  build_loss(g2);
  OptimizerConfig c{.kind = OptimizerKind::NAdam, .lr = 0.05, .eps = 1e-8, .clip_grad_norm = 0.5};
  Optimizer o1(g1, c);
  Optimizer o2(g2, o1);
  CompiledStep s1 = g1.compile(), s2 = g2.compile();
  Reference ref(o1.config(), {all_params(0.05, 0)});
  for (int run = 0; run < 5; ++run) {
    if (run == 3) o2.set_lr(0.02), ref.groups()[0].lr = 0.02;
    (run % 2 ? s2 : s1).run();
    ref.step();
    expect_values(*store, ref, run);
  }
  EXPECT_EQ(o1.steps(), 5u);
  EXPECT_EQ(o1.lr(), 0.02);
}

// The store keeps the moments; a new optimizer over it (not shared) starts them from zero at t = 1.
TEST(Optim, FreshOptimizerRestartsItsState) {
  auto store = std::make_shared<ParameterStore>(3);
  Graph g1(test::device(), Graph::Mode::Capture, store), g2(test::device(), Graph::Mode::Capture, store);
  build_loss(g1);
  build_loss(g2);
  OptimizerConfig c{.kind = OptimizerKind::Adam, .lr = 0.05, .eps = 1e-8};
  Optimizer first(g1, c);
  CompiledStep s1 = g1.compile();
  for (int run = 0; run < 3; ++run) s1.run();
  Optimizer second(g2, c);
  CompiledStep s2 = g2.compile();
  Reference ref(second.config(), {all_params(0.05, 0)});
  for (size_t k = 0; k < kParams.size(); ++k) ref.set_values(k, store->read_values(store->find(kParams[k].name)));
  for (int run = 0; run < 3; ++run) {
    s2.run();
    ref.step();
    expect_values(*store, ref, run);
  }
  EXPECT_EQ(first.steps(), 3u);
  EXPECT_EQ(second.steps(), 3u);
}

TEST(Optim, ErrorsNameTheProblem) {
  auto expect_error = [](const std::function<void()>& fn, const std::string& needle) {
    try {
      fn();
      ADD_FAILURE() << "expected an error mentioning '" << needle << "'";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error(
      [] {
        Graph g(test::device());
        build_loss(g);
        OptimizerConfig c{.kind = OptimizerKind::Adam};
        c.groups = {{.parameters = {"a", "nope"}}};
        Optimizer opt(g, c);
      },
      "nope");
  expect_error(
      [] {
        Graph g(test::device());
        build_loss(g);
        OptimizerConfig c{.kind = OptimizerKind::Adam};
        c.groups = {{.parameters = {"a", "b"}}, {.parameters = {"b"}}};
        Optimizer opt(g, c);
      },
      "one group only");
  expect_error(
      [] {
        Graph g(test::device());
        build_loss(g);
        Optimizer opt(g, {.kind = OptimizerKind::SGD, .lr = 0.1, .nesterov = true});
      },
      "Nesterov");
  expect_error(
      [] {
        Graph g(test::device());
        g.parameter("w", {3}, Init::zeros());
        Optimizer opt(g, {.kind = OptimizerKind::SGD});
      },
      "backward");
  expect_error(
      [] {
        Graph g(test::device(), Graph::Mode::Eager);
        Optimizer opt(g, {.kind = OptimizerKind::SGD});
      },
      "captured");
  expect_error([] { parse_optimizer("lbfgs"); }, "adamw");
  expect_error(
      [] {
        Graph g(test::device());
        build_loss(g);
        Optimizer opt(g, {.kind = OptimizerKind::SGD});
        opt.set_group_lr(1, 0.1);
      },
      "group 1");
}

}  // namespace
}  // namespace vkp

namespace vkp {
namespace {

// A parameter of more than 65535 * 256 floats: Adam's one dispatch folds its workgroups into two grid rows,
// and every float must be updated exactly once. (Once the kernels' index of the second row
// repeated the first row's, so about half of such a parameter was updated twice per step, racing, and a
// depth-14 ViT's training was not reproducible.) One step from zero state moves each value by
// lr * g / (|g| + eps) with g = the constant weights of the loss sum(w * p).
TEST(Optim, AdamUpdatesEveryValueOfAParameterPastOneGridRowOnce) {
  const int64_t n = 65535 * 256 + 1001;
  auto store = std::make_shared<ParameterStore>(5);
  Graph g(test::device(), Graph::Mode::Capture, store);
  Tensor p = g.parameter("p", {n}, Init::constant(0.5));
  std::vector<float> w(static_cast<size_t>(n));
  for (size_t i = 0; i < w.size(); ++i) w[i] = float(int(i % 7) - 3) * 0.25f + 0.125f;
  g.backward(sum(mul(p, g.constant("w", {n}, w))));
  const double lr = 0.01, eps = 1e-8;
  Adam adam(g, {.lr = lr, .eps = eps});
  CompiledStep step = g.compile();
  step.run();
  std::vector<float> after = store->read_values(store->find("p"));
  size_t wrong = 0, first = 0;
  for (size_t i = 0; i < after.size(); ++i) {
    double want = 0.5 - lr * w[i] / (std::abs(double(w[i])) + eps);
    if (std::abs(after[i] - want) > 1e-6 && wrong++ == 0) first = i;
  }
  EXPECT_EQ(wrong, 0u) << "first wrong value at " << first << " of " << n;
}

}  // namespace
}  // namespace vkp
