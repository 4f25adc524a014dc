// Data-parallel training across the ranks of one mpirun (tests.ddp: `mpirun -np 2`). Every rank runs every test;
// a reference single-process run is trained on each rank beside the data-parallel one (Graph::sync_gradients off),
// so both are in one process. Only rank 0 prints gtest's report; a failure on any rank fails the job.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "layers/conv2d_module.h"
#include "layers/ops/batch_norm.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/gradient_sync.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/common/epoch_order.h"
#include "trainers/tools/mlp_example.h"

namespace vkp {
namespace {

std::shared_ptr<Device> device() {
  static std::shared_ptr<Device> dev = Device::open({.selector = "", .validation = true});
  return dev;
}

MlpConfig config(bool data_parallel) {
  MlpConfig c;
  c.inputs = 16;
  c.hidden = 48;
  c.hidden_layers = 2;
  c.batch = 24;  // 12 per rank on two ranks
  c.samples = 240;
  c.steps = 40;
  c.lr = 1e-2f;
  c.seed = 7;
  c.data_parallel = data_parallel;
  return c;
}

struct Scoped {
  explicit Scoped(GradientSyncOptions o) : saved(World::get().gradient_sync) { World::get().gradient_sync = o; }
  ~Scoped() { World::get().gradient_sync = saved; }
  GradientSyncOptions saved;
};

MlpResult train(const GradientSyncOptions& options, bool data_parallel = true) {
  Scoped scoped(options);
  return train_mlp(device(), config(data_parallel));
}

std::vector<float> random_floats_shifted(size_t n, uint64_t seed, float shift) {
  Rng rng(seed, "ddp_ranks");
  std::vector<float> v(n);
  for (float& x : v) x = shift + float(rng.uniform(-1, 1));
  return v;
}

// max |a - b| / (|b| + 0.01): relative, with values near zero (which Adam moves by round-off) measured against 0.01.
double max_relative_difference(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i)
    worst = std::max(worst, std::abs(double(a[i]) - double(b[i])) / (std::abs(double(b[i])) + 1e-2));
  return worst;
}

// Every rank holds the same bits (a hash per value would be overkill: the min and max of every value agree).
void expect_same_on_every_rank(const std::vector<float>& values) {
  std::vector<uint64_t> bits(values.size());
  for (size_t i = 0; i < values.size(); ++i) {
    uint32_t b = 0;
    std::memcpy(&b, &values[i], 4);
    bits[i] = b;
  }
  EXPECT_EQ(World::get().first_difference(bits, "comparing the parameters"), -1);
}

TEST(Ddp, RunsOnTwoRanks) { ASSERT_EQ(World::get().size(), 2) << "run under mpirun -np 2"; }

TEST(Ddp, TwoRanksAtHalfTheBatchTrainAsOneRankAtTheWholeBatch) {
  MlpResult reference = train({}, false);
  MlpResult ranks = train({});
  ASSERT_EQ(ranks.losses.size(), reference.losses.size());
  const double losses = max_relative_difference(ranks.losses, reference.losses);
  const double parameters = max_relative_difference(ranks.final_parameters, reference.final_parameters);
  if (World::get().root())
    std::printf("max relative difference to one rank after %zu steps: losses %.3g, parameters %.3g\n",
                ranks.losses.size(), losses, parameters);
  EXPECT_LT(losses, 1e-4);
  EXPECT_LT(parameters, 1e-4);
  EXPECT_LT(ranks.losses.back(), 0.5f * ranks.losses.front());  // it trained
  expect_same_on_every_rank(ranks.final_parameters);
}

// A bucket per parameter: an all-reduce started before its gradient were final would change the result.
TEST(Ddp, OverlapAndBucketSizesGiveTheSameBits) {
  MlpResult overlap = train({.bucket_mb = 1e-6, .overlap = true});
  MlpResult after = train({.bucket_mb = 1e-6, .overlap = false});
  ASSERT_EQ(overlap.final_parameters.size(), after.final_parameters.size());
  EXPECT_EQ(std::memcmp(overlap.final_parameters.data(), after.final_parameters.data(),
                        overlap.final_parameters.size() * sizeof(float)),
            0);
  EXPECT_EQ(std::memcmp(overlap.losses.data(), after.losses.data(), overlap.losses.size() * sizeof(float)), 0);
  MlpResult one_bucket = train({.bucket_mb = 1024});
  EXPECT_LT(max_relative_difference(one_bucket.final_parameters, overlap.final_parameters), 1e-5);
  MlpResult reference = train({}, false);
  EXPECT_LT(max_relative_difference(overlap.final_parameters, reference.final_parameters), 1e-4);
}

// Every sample of an epoch lands on exactly one rank.
TEST(Ddp, ShardsAreDisjointAndTogetherTheEpoch) {
  const int samples = 60, batch = 6;
  World& world = World::get();
  EpochOrder order(samples, 3, "test.order");
  std::vector<double> seen(size_t(samples), 0);
  for (int step = 0; step < samples / batch; ++step) {
    std::vector<int> shard = order.next_shard(batch, world.rank(), world.size());
    EXPECT_EQ(int(shard.size()), batch / world.size());
    for (int s : shard) seen[size_t(s)] += 1;
  }
  world.sum(seen.data(), seen.size(), "counting the samples");
  for (int s = 0; s < samples; ++s) EXPECT_EQ(seen[size_t(s)], 1.0) << "sample " << s;
}

TEST(Ddp, CheckSyncNamesTheFirstParameterThatDiffers) {
  World& world = World::get();
  ParameterStore store(5);
  store.declare("a", {3}, Init::constant(1));
  store.declare("b", {2, 5}, Init::constant(2));
  store.declare("c", {4}, Init::constant(3));
  store.materialize(*device());
  EXPECT_NO_THROW(check_parameters_in_sync(store, "at the start"));
  if (world.rank() == 1) store.write_values(1, std::vector<float>(10, 2.0f + 1e-6f));
  try {
    check_parameters_in_sync(store, "after step 3");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("differ after step 3, first in 'b'"), std::string::npos) << e.what();
  }
  // And a data-parallel run checked every 5 steps passes.
  Scoped scoped({.check_sync_every = 5});
  EXPECT_NO_THROW(train_mlp(device(), config(true)));
}

// conv 3x3 -> BatchNorm (train) -> ReLU -> MSE, Adam: `rows` images of the global batch's `global` (this rank's
// share, or all of them for the reference); parameters and running statistics after `steps` steps, and the losses.
struct BnRun {
  std::vector<float> losses, parameters;
};

BnRun train_conv_bn(int rank, int ranks, bool sync_bn, bool data_parallel) {
  const int global = 8, channels = 3, h = 5, w = 7, steps = 6;
  const int rows = global / ranks;
  Scoped scoped({.sync_batch_norm = sync_bn});
  Graph g(device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(9));
  g.sync_gradients = data_parallel;
  Tensor x = g.input("x", {rows, channels, h, w}), target = g.input("target", {rows, 4, h, w});
  Conv2d conv(g, "conv", channels, 4, 3, Conv2dOptions::square(1, 1), false);  // no bias before BN, as in ResNets
  BatchNorm2d bn(g, "bn", 4);
  Tensor loss = mse_loss(relu(bn(conv(x))), target);
  g.backward(loss);
  Adam adam(g, {.lr = 0.05});
  CompiledStep step = g.compile();
  BnRun r;
  const size_t image = size_t(channels * h * w), out = size_t(4 * h * w);
  for (int s = 0; s < steps; ++s) {
    // The global batch (the same on every rank; shifted so that its mean is far from zero), and this rank's rows.
    std::vector<float> all_x = random_floats_shifted(size_t(global) * image, 50 + uint64_t(s), 3.0f);
    std::vector<float> all_t = random_floats_shifted(size_t(global) * out, 70 + uint64_t(s), 0.5f);
    std::vector<float> bx, bt;
    for (int b = rank; b < global; b += ranks) {
      bx.insert(bx.end(), all_x.begin() + long(size_t(b) * image), all_x.begin() + long(size_t(b + 1) * image));
      bt.insert(bt.end(), all_t.begin() + long(size_t(b) * out), all_t.begin() + long(size_t(b + 1) * out));
    }
    step.upload(x, bx);
    step.upload(target, bt);
    step.run();
    double value = step.read_scalar(loss);
    if (data_parallel) value = World::get().average(value, "the loss");
    r.losses.push_back(float(value));
  }
  r.parameters = g.parameters().snapshot();  // the running statistics included
  return r;
}

TEST(Ddp, SyncBatchNormEqualsOneRankOnTheGlobalBatch) {
  World& world = World::get();
  const BnRun reference = train_conv_bn(0, 1, false, false);
  const BnRun synced = train_conv_bn(world.rank(), world.size(), true, true);
  const BnRun own = train_conv_bn(world.rank(), world.size(), false, true);
  const double sync_losses = max_relative_difference(synced.losses, reference.losses);
  const double sync_params = max_relative_difference(synced.parameters, reference.parameters);
  const double own_params = max_relative_difference(own.parameters, reference.parameters);
  if (world.root())
    std::printf("max relative difference to one rank on the global batch: --sync-bn losses %.3g, parameters %.3g; "
                "per-rank statistics: parameters %.3g\n",
                sync_losses, sync_params, own_params);
  EXPECT_LT(sync_losses, 1e-4);
  EXPECT_LT(sync_params, 1e-4);
  EXPECT_GT(own_params, 1e-3);  // without it the ranks' statistics differ: the comparison can tell
  expect_same_on_every_rank(synced.parameters);
}

TEST(Ddp, OnlyRankZeroWritesTheCheckpoint) {
  const std::string path = "ddp_ranks_checkpoint.safetensors";
  World& world = World::get();
  if (world.root()) std::filesystem::remove(path);
  world.barrier("removing the old checkpoint");
  MlpConfig c = config(true);
  c.steps = 4;
  c.checkpoint = path;
  train_mlp(device(), c);
  world.barrier("training");
  EXPECT_TRUE(std::filesystem::exists(path));
}

}  // namespace
}  // namespace vkp

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  vkp::World& world = vkp::World::get();
  if (!world.root()) {  // rank 0 reports; the others only fail
    auto& listeners = testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
  }
  int status = RUN_ALL_TESTS();
  int errors = vkp::Device::validation_error_count().load();
  if (errors > 0) {
    std::fprintf(stderr, "%s: %d Vulkan validation error(s)\n", world.label().c_str(), errors);
    status = 1;
  }
  double failed = status != 0;
  world.sum(&failed, 1, "collecting the results");
  vkp::World::finalize();
  return failed > 0 ? 1 : 0;
}
