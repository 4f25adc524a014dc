// The captured-step machinery: planning, barriers, replay, eager/captured agreement, errors.
#include <gtest/gtest.h>

#include <filesystem>

#include "layers/ops/eltwise.h"
#include "layers/optimizers.h"
#include "layers/ops/reduce.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/kernels.h"
#include "runtime/planner.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp {
namespace {

TEST(Planner, ReusesMemoryOfDeadTensors) {
  // a: nodes 0-1, b: 1-2, c: 2-3, d: 3-4; a and c (and b and d) never live together.
  std::vector<LiveRange> ranges = {{0, 100, 0, 1}, {1, 100, 1, 2}, {2, 100, 2, 3}, {3, 100, 3, 4}};
  MemoryPlan plan = plan_memory_offsets(ranges, 16);
  EXPECT_EQ(plan.unplanned_bytes, 4u * 112);
  EXPECT_EQ(plan.arena_bytes, 2u * 112);
  EXPECT_EQ(plan.offsets[0], plan.offsets[2]);
  EXPECT_NE(plan.offsets[0], plan.offsets[1]);
  for (uint64_t o : plan.offsets) EXPECT_EQ(o % 16, 0u);
}

TEST(Planner, NeverOverlapsLiveTensors) {
  Rng rng(5);
  std::vector<LiveRange> ranges;
  for (int i = 0; i < 200; ++i) {
    size_t first = rng.below(100);
    ranges.push_back({i, 4 + rng.below(5000), first, first + rng.below(30)});
  }
  MemoryPlan plan = plan_memory_offsets(ranges, 16);
  for (size_t i = 0; i < ranges.size(); ++i)
    for (size_t j = i + 1; j < ranges.size(); ++j) {
      bool live_together = ranges[i].first <= ranges[j].last && ranges[j].first <= ranges[i].last;
      bool overlap = plan.offsets[i] < plan.offsets[j] + ranges[j].bytes && plan.offsets[j] < plan.offsets[i] + ranges[i].bytes;
      ASSERT_FALSE(live_together && overlap) << i << " and " << j;
    }
  EXPECT_LT(plan.arena_bytes, plan.unplanned_bytes);
}

// y = sum((a + b) * c) over a chain long enough that memory reuse matters.
TEST(CompiledStep, ReplayMatchesEagerAndReusesMemory) {
  auto dev = test::device();
  std::vector<float> a = test::random_floats(301, 1), b = test::random_floats(301, 2), c = test::random_floats(301, 3);
  auto build = [&](Graph& g, Tensor ta, Tensor tb, Tensor tc) {
    Tensor x = add(ta, tb);
    for (int i = 0; i < 6; ++i) x = relu(mul(x, tc));
    return sum(x);
  };
  Graph eager(dev, Graph::Mode::Eager);
  float want = eager.read(build(eager, eager.constant("a", {301}, a), eager.constant("b", {301}, b),
                                eager.constant("c", {301}, c)))[0];

  Graph g(dev);
  Tensor ta = g.input("a", {301}), tb = g.input("b", {301}), tc = g.input("c", {301});
  Tensor y = build(g, ta, tb, tc);
  g.retain(y);
  CompiledStep step = g.compile();
  step.upload("a", a);
  step.upload("b", b);
  step.upload("c", c);
  for (int run = 0; run < 3; ++run) {
    step.run();
    EXPECT_EQ(step.read_scalar(y), want) << "run " << run;
  }
  EXPECT_LT(step.stats().arena_bytes, step.stats().unplanned_bytes);
  // New inputs take effect without re-recording.
  std::vector<float> zeros(301, 0.0f);
  step.upload("a", zeros);
  step.upload("b", zeros);
  step.run();
  EXPECT_EQ(step.read_scalar(y), 0.0f);
}

TEST(CompiledStep, BarriersOnlyWhereHazardsExist) {
  Graph g(test::device());
  Tensor x = g.input("x", {64});
  // Four independent ops on one input: no hazard between them, so no barrier.
  std::vector<Tensor> outs;
  for (int i = 0; i < 4; ++i) outs.push_back(scale(x, float(i + 1)));
  for (auto& t : outs) g.retain(t);
  CompiledStep independent = g.compile();
  EXPECT_EQ(independent.stats().nodes, 4u);
  EXPECT_EQ(independent.stats().barriers, 0u);

  Graph chain(test::device());
  Tensor y = chain.input("x", {64});
  for (int i = 0; i < 4; ++i) y = scale(y, 2.0f);  // each reads the previous one's output
  chain.retain(y);
  CompiledStep dependent = chain.compile();
  EXPECT_EQ(dependent.stats().barriers, 3u);
  dependent.upload("x", std::vector<float>(64, 1.0f));
  dependent.run();
  EXPECT_EQ(dependent.read(y)[17], 16.0f);
}

TEST(CompiledStep, ReadingAReusedTemporaryIsAnError) {
  Graph g(test::device());
  Tensor x = g.input("x", {8});
  Tensor hidden = scale(x, 2.0f);
  Tensor y = scale(hidden, 3.0f);
  g.retain(y);
  CompiledStep step = g.compile();
  step.upload("x", std::vector<float>(8, 1.0f));
  step.run();
  EXPECT_EQ(step.read(y)[0], 6.0f);
  EXPECT_THROW(step.read(hidden), Error);
}

TEST(CompiledStep, UploadChecksNamesAndSizes) {
  Graph g(test::device());
  Tensor x = g.input("x", {8});
  g.retain(scale(x, 1.0f));
  CompiledStep step = g.compile();
  try {
    step.upload("x", std::vector<float>(7));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'x'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[8]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(step.upload("nope", std::vector<float>(8)), Error);
}

TEST(CompiledStep, ProfileListsEveryOp) {
  Graph g(test::device());
  Tensor x = g.input("x", {1000});
  Tensor y = sum(relu(scale(x, 2.0f)));
  g.retain(y);
  CompiledStep step = g.compile(/*profile=*/true);
  step.upload("x", std::vector<float>(1000, 1.0f));
  step.run();
  auto times = step.profile();
  std::vector<std::string> ops;
  for (const auto& t : times) ops.push_back(t.op);
  for (const char* op : {"scale", "relu", "sum"}) EXPECT_NE(std::find(ops.begin(), ops.end(), op), ops.end()) << op;
  EXPECT_GE(step.device_ms(), 0.0);
  EXPECT_NE(CompiledStep::format_profile(times).find("total"), std::string::npos);
}

TEST(Graph, ShapeMismatchNamesOpAndShapes) {
  Graph g(test::device(), Graph::Mode::Eager);
  Tensor a = g.constant("a", {3, 4}, std::vector<float>(12));
  Tensor b = g.constant("b", {5}, std::vector<float>(5));
  try {
    add(a, b);
    FAIL();
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("add"), std::string::npos) << m;
    EXPECT_NE(m.find("[3, 4]"), std::string::npos) << m;
    EXPECT_NE(m.find("[5]"), std::string::npos) << m;
  }
}

TEST(Graph, TensorBeyondStorageBufferRangeIsANamedError) {
  Graph g(test::device());
  uint64_t limit = test::device()->profile().max_storage_buffer_range;
  int64_t too_many = int64_t(limit / 4) + 1;
  Tensor x = g.input("huge_input", {too_many});
  g.retain(scale(x, 1.0f));
  try {
    g.compile();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("huge_input"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("maxStorageBufferRange"), std::string::npos) << e.what();
  }
}

TEST(Graph, ParametersSharedByNameAcrossGraphs) {
  auto store = std::make_shared<ParameterStore>(7);
  Graph train(test::device(), Graph::Mode::Capture, store);
  Tensor w = train.parameter("w", {5}, Init::uniform(-1, 1));
  Tensor loss = sum(mul(w, w));
  train.backward(loss);
  CompiledStep step = train.compile();
  step.run();
  std::vector<float> values = store->read_values(0), grads = store->read_grads(0);
  for (size_t i = 0; i < 5; ++i) EXPECT_FLOAT_EQ(grads[i], 2 * values[i]);

  Graph eval(test::device(), Graph::Mode::Capture, store);
  Tensor w2 = eval.parameter("w", {5}, Init::zeros());  // same name: the same storage, init ignored
  Tensor y = sum(w2);
  eval.retain(y);
  CompiledStep eval_step = eval.compile();
  eval_step.run();
  float expected = 0;
  for (float v : values) expected += v;
  EXPECT_NEAR(eval_step.read_scalar(y), expected, 1e-5);
  EXPECT_THROW(eval.parameter("w", {6}, Init::zeros()), Error);
}

// Keeping the best epoch: a snapshot taken before training steps puts back exactly those values; one of another
// store's size is refused.
TEST(Graph, ParameterSnapshotRestoresTheValuesItTook) {
  auto store = std::make_shared<ParameterStore>(5);
  Graph g(test::device(), Graph::Mode::Capture, store);
  Tensor a = g.parameter("a", {7}, Init::uniform(-1, 1));
  Tensor b = g.parameter("b", {3, 2}, Init::uniform(-1, 1));
  g.backward(add(sum(mul(a, a)), sum(mul(b, b))));
  SGD sgd(g, {.lr = 0.1});
  CompiledStep step = g.compile();
  step.run();  // materializes and takes one step
  const std::vector<float> a0 = store->read_values(0), b0 = store->read_values(1);
  const std::vector<float> saved = store->snapshot();
  EXPECT_EQ(saved.size(), size_t(store->total_floats()));
  step.run();
  ASSERT_NE(store->read_values(0), a0) << "the second step should change the values";
  store->restore(saved);
  EXPECT_EQ(store->read_values(0), a0);
  EXPECT_EQ(store->read_values(1), b0);
  EXPECT_THROW(store->restore(std::vector<float>(3)), Error);
}

// A tensor used by many ops gets one gradient contribution per use, summed as they arrive; each sum is a new
// temporary, which grows the graph's tables while the sum is being recorded (this once lost contributions).
TEST(Graph, GradientOfAWidelyUsedTensorSumsEveryUse) {
  auto store = std::make_shared<ParameterStore>(3);
  Graph g(test::device(), Graph::Mode::Capture, store);
  const int64_t n = 7;
  Tensor w = g.parameter("w", {n}, Init::uniform(-1, 1));
  Tensor loss;
  double coefficient_sum = 0;  // d loss / d w_i = sum of the scale factors, for every i
  for (int use = 0; use < 150; ++use) {
    float c = 0.25f + 0.01f * float(use);
    coefficient_sum += double(c);
    Tensor term = sum(scale(w, c));
    loss = loss.valid() ? add(loss, term) : term;
  }
  g.backward(loss);
  CompiledStep step = g.compile();
  step.run();
  std::vector<float> grads = store->read_grads(0);
  ASSERT_EQ(grads.size(), size_t(n));
  for (float v : grads) EXPECT_NEAR(v, coefficient_sum, 1e-4 * coefficient_sum);
}

TEST(Kernels, PipelineCacheIsWrittenToDisk) {
  auto dir = std::filesystem::temp_directory_path() / ("vkpose-cache-" + std::to_string(::getpid()));
  setenv("XDG_CACHE_HOME", dir.c_str(), 1);
  std::string path;
  {
    auto dev = Device::open({.validation = true});
    path = dev->kernels().cache_path();
    Graph g(dev, Graph::Mode::Eager);
    scale(g.constant("x", {4}, {1, 2, 3, 4}), 2.0f);
  }
  EXPECT_TRUE(std::filesystem::exists(path)) << path;
  EXPECT_GT(std::filesystem::file_size(path), 0u);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vkp

namespace vkp {
namespace {

// Past the device's memory limit (the heap, its budget, the host's free memory or VKPOSE_DEVICE_MEMORY_LIMIT),
// compile() names the tensor that did not fit and the limit. The limit is set just above what is in use, so the
// test allocates little whatever the heap's size (Mesa 25's lavapipe reports the host's whole memory).
TEST(Graph, ExceedingTheMemoryLimitIsANamedError) {
  auto dev = test::device();
  const uint64_t limit = dev->memory_limit();
  const std::string source = "the test's limit";
  dev->set_memory_limit(dev->memory_in_use() + (48ull << 20), source);
  struct Restore {
    std::shared_ptr<Device> dev;
    uint64_t limit;
    ~Restore() { dev->set_memory_limit(limit, dev->profile().memory_limit_source); }
  } restore{dev, limit};
  Graph g(dev);
  Tensor total;
  for (int i = 0; i < 6; ++i) {
    Tensor x = g.input("big" + std::to_string(i), {int64_t(4) << 20});  // 16 MiB each
    total = total.valid() ? add(total, x) : x;
  }
  g.retain(total);
  try {
    g.compile();
    FAIL() << "expected an out-of-memory error";
  } catch (const Error& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("'big"), std::string::npos) << m;
    EXPECT_NE(m.find("limit"), std::string::npos) << m;
    EXPECT_NE(m.find(source), std::string::npos) << m;
  }
  EXPECT_LT(dev->memory_in_use(), dev->memory_limit());
}

// The limit follows the heap, capped by the host's free memory on a CPU device, and never exceeds the heap.
TEST(Device, MemoryLimitIsWithinTheHeapAndTheHostsMemory) {
  const auto& p = test::device()->profile();
  ASSERT_FALSE(p.heap_sizes.empty());
  EXPECT_GT(p.memory_limit, 0u);
  EXPECT_LE(p.memory_limit, *std::max_element(p.heap_sizes.begin(), p.heap_sizes.end()));
  EXPECT_FALSE(p.memory_limit_source.empty());
}

}  // namespace
}  // namespace vkp
