// The data-parallel split of a training step (runtime/gradient_sync.h, CompiledStep): where the buckets fall, and
// that the step recorded as bucket parts computes the same bits as the step recorded as one command buffer. The
// averaging across ranks is tested under mpirun (tests/distributed/ddp_ranks.cpp).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>

#include "layers/linear.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "runtime/distributed.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp {
namespace {

// Three linear layers (odd widths), MSE, Adam: six parameters, declared first layer first.
struct SmallNet {
  std::unique_ptr<Graph> g;
  Tensor x, target, loss;
};

// `average`: the first layer's output is averaged across the ranks (Graph::average_across_ranks) before the second
// layer reads it, as SyncBatchNorm's statistics are.
SmallNet small_net(uint64_t seed, bool average = false) {
  SmallNet n;
  n.g = std::make_unique<Graph>(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(seed));
  Graph& g = *n.g;
  n.x = g.input("x", {9, 13});
  n.target = g.input("target", {9, 5});
  Tensor h = Linear(g, "l0", 13, 23)(n.x, Activation::ReLU);
  if (average) g.average_across_ranks({h});
  h = Linear(g, "l1", 23, 17)(h, Activation::ReLU);
  n.loss = mse_loss(Linear(g, "l2", 17, 5)(h), n.target);
  g.backward(n.loss);
  return n;
}

// Restores the world's options after a test changes them.
struct SyncOptions {
  explicit SyncOptions(GradientSyncOptions o) : saved(World::get().gradient_sync) { World::get().gradient_sync = o; }
  ~SyncOptions() { World::get().gradient_sync = saved; }
  GradientSyncOptions saved;
};

struct Trained {
  std::vector<float> losses, parameters;
  StepStats stats;
};

Trained train(const GradientSyncOptions& options, bool profile, int steps, bool average = false) {
  SyncOptions scoped(options);
  SmallNet n = small_net(11, average);
  Adam adam(*n.g, {.lr = 1e-2});
  CompiledStep step = n.g->compile(profile);
  Trained t;
  t.stats = step.stats();
  for (int s = 0; s < steps; ++s) {
    step.upload(n.x, test::random_floats(9 * 13, 100 + uint64_t(s)));
    step.upload(n.target, test::random_floats(9 * 5, 200 + uint64_t(s)));
    step.run();
    t.losses.push_back(step.read_scalar(n.loss));
    if (profile) {
      auto times = step.profile();
      EXPECT_TRUE(std::any_of(times.begin(), times.end(), [](const OpTime& o) { return o.op == "adam"; }));
      EXPECT_GT(step.device_ms(), 0.0);
    }
  }
  t.parameters = n.g->parameters().snapshot();
  return t;
}

void expect_same_bits(const Trained& a, const Trained& b) {
  ASSERT_EQ(a.losses.size(), b.losses.size());
  for (size_t i = 0; i < a.losses.size(); ++i)
    EXPECT_EQ(std::memcmp(&a.losses[i], &b.losses[i], sizeof(float)), 0) << "loss of step " << i;
  ASSERT_EQ(a.parameters.size(), b.parameters.size());
  EXPECT_EQ(std::memcmp(a.parameters.data(), b.parameters.data(), a.parameters.size() * sizeof(float)), 0);
}

TEST(CompiledStepSplit, BucketPartsComputeTheSameBitsAsOneCommandBuffer) {
  Trained whole = train({}, false, 6);
  EXPECT_EQ(whole.stats.command_buffers, 1u);
  EXPECT_EQ(whole.stats.gradient_buckets, 0u);

  // A bucket per parameter: the backward pass in several parts, the optimizer after them.
  Trained parts = train({.bucket_mb = 1e-6, .overlap = true, .force_split = true}, false, 6);
  EXPECT_EQ(parts.stats.gradient_buckets, 6u);
  EXPECT_GT(parts.stats.command_buffers, 2u);
  expect_same_bits(whole, parts);

  // Without overlap: the whole backward pass, then the optimizer.
  Trained two = train({.bucket_mb = 1e-6, .overlap = false, .force_split = true}, false, 6);
  EXPECT_EQ(two.stats.command_buffers, 2u);
  expect_same_bits(whole, two);
}

TEST(CompiledStepSplit, ProfilesEveryPart) {
  Trained whole = train({}, true, 2);
  Trained parts = train({.bucket_mb = 1e-6, .overlap = true, .force_split = true}, true, 2);
  expect_same_bits(whole, parts);
}

TEST(CompiledStepSplit, AnAverageInTheForwardPassSplitsItThere) {
  Trained whole = train({}, false, 4, true);
  EXPECT_EQ(whole.stats.command_buffers, 1u);  // one rank, no split asked: the average is not even recorded
  Trained parts = train({.bucket_mb = 1024, .overlap = true, .force_split = true}, false, 4, true);
  // Before the average, from it to the optimizer, the optimizer.
  EXPECT_EQ(parts.stats.command_buffers, 3u);
  EXPECT_EQ(parts.stats.gradient_buckets, 1u);
  expect_same_bits(whole, parts);
  Trained plain = train({}, false, 4, false);
  expect_same_bits(whole, plain);  // on one rank the average is the identity
}

TEST(GradientSyncPlan, BucketsTakeTheLastLayersFirstAndCoverEveryGradient) {
  SmallNet n = small_net(5);
  Adam adam(*n.g, {});
  CompiledStep step = n.g->compile();
  const ParameterStore& store = n.g->parameters();
  ASSERT_EQ(store.entries().size(), 6u);

  GradientSyncPlan each = plan_gradient_sync(*n.g, 1);
  EXPECT_EQ(each.sync_node, size_t(n.g->gradients_complete_at()));
  ASSERT_EQ(each.buckets.size(), 6u);
  // The output layer's gradients are final before the first layer's: its buckets come first and are ready earlier.
  for (size_t b = 0; b < 6; ++b) {
    ASSERT_EQ(each.buckets[b].parameters.size(), 1u);
    const auto& e = store.entry(each.buckets[b].parameters[0]);
    EXPECT_EQ(each.buckets[b].first_float, e.offset);
    EXPECT_EQ(each.buckets[b].floats, uint64_t(e.numel));
    EXPECT_LT(each.buckets[b].ready_after, each.sync_node);
    if (b > 0) {
      EXPECT_GE(each.buckets[b].ready_after, each.buckets[b - 1].ready_after);
    }
  }
  auto bucket_of = [&](const std::string& name) {
    int index = store.find(name);
    for (size_t b = 0; b < 6; ++b)
      if (each.buckets[b].parameters[0] == index) return b;
    ADD_FAILURE() << name << " is in no bucket";
    return size_t(0);
  };
  EXPECT_LT(each.buckets[bucket_of("l2.weight")].ready_after, each.buckets[bucket_of("l0.weight")].ready_after);

  // One large bucket: every gradient from the first parameter's offset to the end of the last.
  GradientSyncPlan one = plan_gradient_sync(*n.g, uint64_t(1) << 30);
  ASSERT_EQ(one.buckets.size(), 1u);
  const auto& last = store.entries().back();
  EXPECT_EQ(one.buckets[0].first_float, store.entries().front().offset);
  EXPECT_EQ(one.buckets[0].first_float + one.buckets[0].floats, last.offset + uint64_t(last.numel));
  EXPECT_EQ(one.buckets[0].parameters.size(), 6u);
  EXPECT_EQ(one.buckets[0].ready_after, each.buckets.back().ready_after);
}

TEST(GradientSyncPlan, AGraphWithoutAnOptimizerHasNoBuckets) {
  SmallNet n = small_net(5);
  CompiledStep step = n.g->compile();
  EXPECT_TRUE(plan_gradient_sync(*n.g, 1).buckets.empty());
}

}  // namespace
}  // namespace vkp
