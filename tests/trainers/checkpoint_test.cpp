// Weights and checkpoints: load reports by name, checkpoint round trips of parameters and Adam state, errors
// that name the mismatch, and the MLP example resumed from a checkpoint bit for bit.
#include "trainers/io/checkpoint.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <optional>

#include "layers/linear.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/step.h"
#include "test_support.h"
#include "trainers/tools/mlp_example.h"

namespace vkp {
namespace {

namespace fs = std::filesystem;

using CheckpointTest = test::TempDirTest;
using MlpCheckpointTest = test::TempDirTest;

// The message of the Error `f` throws ("" and a test failure when it throws none).
template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no Error thrown";
  return "";
}

#define EXPECT_CONTAINS(text, part) EXPECT_NE(std::string(text).find(part), std::string::npos) << (text)

bool bit_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// A store of named parameters, materialized on the test device.
std::shared_ptr<ParameterStore> make_store(const std::vector<std::pair<std::string, Shape>>& params,
                                           uint64_t seed = 1) {
  auto store = std::make_shared<ParameterStore>(seed);
  for (const auto& [name, shape] : params) store->declare(name, shape, Init::uniform(-1, 1));
  store->materialize(*test::device());
  return store;
}

// A two-layer regression net trained by a compiled step with its own store and optimizer.
struct TinyModel {
  explicit TinyModel(uint64_t seed, OptimizerConfig optimizer = {.kind = OptimizerKind::Adam, .lr = 0.01})
      : g(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(seed)) {
    x = g.input("x", {4, 3});
    target = g.input("target", {4, 2});
    Tensor h = Linear(g, "lin0", 3, 5)(x, Activation::ReLU);
    loss = mse_loss(Linear(g, "lin1", 5, 2)(h), target);
    g.backward(loss);
    opt.emplace(g, std::move(optimizer));
    step.emplace(g.compile());
  }
  float run() {
    step->upload(x, test::random_floats(12, 7));
    step->upload(target, test::random_floats(8, 8));
    step->run();
    return step->read_scalar(loss);
  }
  ParameterStore& store() { return g.parameters(); }

  Graph g;
  Tensor x, target, loss;
  std::optional<Optimizer> opt;
  std::optional<CompiledStep> step;
};

TEST_F(CheckpointTest, LoadParametersReportsMissingUnexpectedAndMisshapedByName) {
  auto store = make_store({{"a", {2, 3}}, {"b", {4}}, {"c", {5}}});
  const std::vector<float> a_before = store->read_values(0);
  SafeTensorsFile file;
  file.tensors["a"] = SafeTensor::from_f32({2, 3}, {1, 2, 3, 4, 5, 6});
  file.tensors["b"] = SafeTensor::from_f32({2, 2}, {1, 2, 3, 4});
  file.tensors["d"] = SafeTensor::from_f32({1}, {9});

  const std::string message = error_of([&] { load_parameters(*store, file); });
  EXPECT_CONTAINS(message, "missing: c; unexpected: d; shape mismatch: b (store [4], file [2, 2])");
  EXPECT_TRUE(bit_equal(store->read_values(0), a_before));  // strict: nothing loaded

  LoadReport report = load_parameters(*store, file, {.strict = false});
  EXPECT_EQ(report.loaded, (std::vector<std::string>{"a"}));
  EXPECT_EQ(report.missing, (std::vector<std::string>{"c"}));
  EXPECT_EQ(report.unexpected, (std::vector<std::string>{"d"}));
  ASSERT_EQ(report.mismatched.size(), 1u);
  EXPECT_EQ(report.mismatched[0].name, "b");
  EXPECT_EQ(report.mismatched[0].expected, (Shape{4}));
  EXPECT_EQ(report.mismatched[0].found, (Shape{2, 2}));
  EXPECT_FALSE(report.complete());
  EXPECT_EQ(store->read_values(0), (std::vector<float>{1, 2, 3, 4, 5, 6}));
}

TEST_F(CheckpointTest, LoadParametersWithAPrefixConvertsHalfFloats) {
  auto store = make_store({{"a", {2}}});
  SafeTensorsFile file;
  const uint16_t half[] = {0x3c00, 0xc100};  // 1.0, -2.5
  file.tensors["backbone.a"] = {"F16", {2}, {}};
  file.tensors["backbone.a"].bytes.resize(4);
  std::memcpy(file.tensors["backbone.a"].bytes.data(), half, 4);
  file.tensors["head.w"] = SafeTensor::from_f32({3}, {1, 2, 3});  // outside the prefix: ignored
  LoadReport report = load_parameters(*store, file, {.prefix = "backbone."});
  EXPECT_TRUE(report.complete());
  EXPECT_EQ(store->read_values(0), (std::vector<float>{1.0f, -2.5f}));

  file.tensors["backbone.extra"] = SafeTensor::from_f32({1}, {0});
  EXPECT_CONTAINS(error_of([&] { load_parameters(*store, file, {.prefix = "backbone."}); }),
                  "(file names carry the prefix 'backbone.'): unexpected: extra");
}

TEST_F(CheckpointTest, SaveParametersWritesOneF32TensorPerParameter) {
  auto store = make_store({{"layer.weight", {3, 2}}, {"layer.bias", {3}}});
  save_parameters(*store, path("w.safetensors"), {{"source", "test"}});
  SafeTensorsFile file = SafeTensorsFile::read(path("w.safetensors"));
  ASSERT_EQ(file.tensors.size(), 2u);
  EXPECT_EQ(file.tensors["layer.weight"].dtype, "F32");
  EXPECT_EQ(file.tensors["layer.weight"].shape, (Shape{3, 2}));
  EXPECT_TRUE(bit_equal(file.tensors["layer.weight"].to_f32(), store->read_values(0)));
  EXPECT_TRUE(bit_equal(file.tensors["layer.bias"].to_f32(), store->read_values(1)));
  EXPECT_EQ(file.metadata.at("source"), "test");

  auto other = make_store({{"layer.bias", {3}}, {"layer.weight", {3, 2}}}, 2);
  EXPECT_TRUE(load_parameters(*other, file).complete());
  EXPECT_TRUE(bit_equal(other->read_values(1), store->read_values(0)));

  ParameterStore unallocated;
  EXPECT_CONTAINS(error_of([&] { load_parameters(unallocated, file); }), "not allocated");
}

TEST_F(CheckpointTest, RoundTripOfParametersAndAdamState) {
  TinyModel trained(1);
  for (int i = 0; i < 3; ++i) trained.run();
  trained.opt->set_lr(0.004);
  EXPECT_EQ(trained.store().state_names(), (std::vector<std::string>{"adam.exp_avg", "adam.exp_avg_sq"}));
  const std::string file = path("ckpt.safetensors");
  save_checkpoint(file, trained.store(), &*trained.opt,
                  {.step = 3, .epoch = 1, .config_json = R"({"width":5})", .extra = {{"rng", "12345"}}});

  TinyModel resumed(99);  // other initial values
  ASSERT_FALSE(bit_equal(resumed.store().read_values(0), trained.store().read_values(0)));
  CheckpointInfo info = load_checkpoint(file, resumed.store(), &*resumed.opt, R"({"width": 5})");
  EXPECT_EQ(info.step, 3u);
  EXPECT_EQ(info.epoch, 1u);
  EXPECT_EQ(info.config_json, R"({"width":5})");
  EXPECT_EQ(info.extra, (std::map<std::string, std::string>{{"rng", "12345"}}));
  EXPECT_EQ(resumed.opt->steps(), 3u);
  EXPECT_EQ(resumed.opt->lr(), 0.004);
  for (size_t i = 0; i < trained.store().entries().size(); ++i) {
    const std::string& name = trained.store().entry(int(i)).name;
    EXPECT_TRUE(bit_equal(resumed.store().read_values(int(i)), trained.store().read_values(int(i)))) << name;
    for (const char* state : {"adam.exp_avg", "adam.exp_avg_sq"})
      EXPECT_TRUE(bit_equal(resumed.store().read_state(state, int(i)), trained.store().read_state(state, int(i))))
          << state << " of " << name;
  }

  // The next step continues exactly: same t, learning rate, moments.
  for (int i = 0; i < 2; ++i) {
    float a = trained.run(), b = resumed.run();
    EXPECT_EQ(std::memcmp(&a, &b, sizeof(float)), 0) << "step " << i << ": " << a << " vs " << b;
  }
  EXPECT_TRUE(bit_equal(resumed.store().read_values(0), trained.store().read_values(0)));
}

// A checkpoint whose parameter holds a NaN, or whose parameter is an integer tensor, is refused naming the tensor,
// and the store keeps every value it had: nothing is written before everything is checked.
TEST_F(CheckpointTest, NonFiniteOrIntegerTensorsAreRefusedBeforeAnythingIsWritten) {
  TinyModel trained(1);
  trained.run();
  const std::string file = path("good.ckpt");
  save_checkpoint(file, trained.store(), &*trained.opt, {.step = 1, .epoch = 0, .config_json = "{}", .extra = {}});
  const SafeTensorsFile good = SafeTensorsFile::read(file);
  std::string key;  // the last parameter tensor: every other one would be written first by a careless loader
  for (const auto& [name, t] : good.tensors)
    if (name.find("lin1.bias") != std::string::npos && name.find("adam") == std::string::npos) key = name;
  ASSERT_FALSE(key.empty());
  const SafeTensor& original = good.tensors.at(key);

  SafeTensorsFile with_nan = good;
  std::vector<float> v = original.to_f32();
  v[1] = std::nanf("");
  with_nan.tensors[key] = SafeTensor::from_f32(original.shape, v);
  with_nan.write(path("nan.ckpt"));
  SafeTensorsFile with_ints = good;
  SafeTensor ints = original;
  ints.dtype = "I32";
  with_ints.tensors[key] = ints;
  with_ints.write(path("ints.ckpt"));

  TinyModel other(99);
  std::vector<std::vector<float>> before;
  for (size_t i = 0; i < other.store().entries().size(); ++i) before.push_back(other.store().read_values(int(i)));
  const std::string nan_error = error_of([&] { load_checkpoint(path("nan.ckpt"), other.store(), &*other.opt); });
  EXPECT_CONTAINS(nan_error, "nan.ckpt");
  EXPECT_CONTAINS(nan_error, "lin1.bias");
  EXPECT_CONTAINS(nan_error, "NaN at element 1");
  const std::string int_error = error_of([&] { load_checkpoint(path("ints.ckpt"), other.store(), &*other.opt); });
  EXPECT_CONTAINS(int_error, "lin1.bias");
  EXPECT_CONTAINS(int_error, "is I32");
  const std::string weights_error =
      error_of([&] { load_parameters(other.store(), SafeTensorsFile::read(path("nan.ckpt")), {.prefix = "param/"}); });
  EXPECT_CONTAINS(weights_error, "NaN");
  for (size_t i = 0; i < before.size(); ++i)
    EXPECT_TRUE(bit_equal(other.store().read_values(int(i)), before[i])) << other.store().entry(int(i)).name;
  load_checkpoint(file, other.store(), &*other.opt);  // the good one still loads
  EXPECT_TRUE(bit_equal(other.store().read_values(0), trained.store().read_values(0)));
}

TEST_F(CheckpointTest, ParametersAndStateAreStoredPerParameterWhateverTheLayout) {
  auto first = make_store({{"a", {3}}, {"b", {5}}});
  first->write_state("sgd.momentum_buffer", 1, {1, 2, 3, 4, 5});
  save_checkpoint(path("c.safetensors"), *first, nullptr, {.step = 7});
  SafeTensorsFile file = SafeTensorsFile::read(path("c.safetensors"));
  std::vector<std::string> names;
  for (const auto& [name, tensor] : file.tensors) names.push_back(name);
  EXPECT_EQ(names, (std::vector<std::string>{"param/a", "param/b", "state/sgd.momentum_buffer/a",
                                             "state/sgd.momentum_buffer/b"}));
  EXPECT_EQ(file.tensors["state/sgd.momentum_buffer/b"].to_f32(), (std::vector<float>{1, 2, 3, 4, 5}));
  EXPECT_EQ(file.metadata.at("format"), "vkpose.checkpoint");
  EXPECT_EQ(file.metadata.at("format_version"), "1");
  EXPECT_EQ(file.metadata.count("optimizer"), 0u);

  auto second = make_store({{"b", {5}}, {"a", {3}}}, 5);  // other declaration order, so other offsets
  CheckpointInfo info = load_checkpoint(path("c.safetensors"), *second, nullptr);
  EXPECT_EQ(info.step, 7u);
  EXPECT_TRUE(bit_equal(second->read_values(0), first->read_values(1)));
  EXPECT_TRUE(bit_equal(second->read_values(1), first->read_values(0)));
}

TEST_F(CheckpointTest, MismatchesAreErrorsNamingTheProblem) {
  TinyModel adam(1);
  adam.run();
  const std::string file = path("adam.safetensors");
  save_checkpoint(file, adam.store(), &*adam.opt, {.step = 1, .config_json = R"({"width":5,"depth":2})"});

  TinyModel other(2);
  const std::vector<float> before = other.store().read_values(0);
  EXPECT_CONTAINS(error_of([&] { load_checkpoint(file, other.store(), &*other.opt, R"({"width":6,"seed":1})"); }),
                  "checkpoint '" + file +
                      "' was written with a different config: depth: 2 in the checkpoint, absent now; width: 5 in "
                      "the checkpoint, 6 now; seed: absent in the checkpoint, 1 now");
  EXPECT_TRUE(bit_equal(other.store().read_values(0), before));  // nothing written

  TinyModel sgd(1, {.kind = OptimizerKind::SGD, .lr = 0.1, .momentum = 0.9});
  EXPECT_CONTAINS(error_of([&] { load_checkpoint(file, sgd.store(), &*sgd.opt); }),
                  "checkpoint '" + file + "' was written by optimizer 'adam', resuming with 'sgd'");

  auto wrong_shape = make_store({{"lin0.weight", {5, 4}}, {"lin0.bias", {5}}, {"lin1.weight", {2, 5}}});
  EXPECT_CONTAINS(error_of([&] { load_checkpoint(file, *wrong_shape, nullptr); }),
                  "checkpoint '" + file +
                      "' does not match the model's parameters: unexpected: lin1.bias; shape mismatch: lin0.weight "
                      "(store [5, 4], file [5, 3])");

  save_checkpoint(path("bare.safetensors"), adam.store(), nullptr, {});
  EXPECT_CONTAINS(error_of([&] { load_checkpoint(path("bare.safetensors"), other.store(), &*other.opt); }),
                  "holds no optimizer state; resuming adam needs it");

  save_parameters(adam.store(), path("weights.safetensors"));
  EXPECT_CONTAINS(error_of([&] { load_checkpoint(path("weights.safetensors"), other.store(), nullptr); }),
                  "not a vkpose checkpoint (metadata 'format' is absent");

  // A state buffer the resuming store lacks (a checkpoint of a model with more optimizer state).
  adam.store().write_state("sgd.momentum_buffer", 0, std::vector<float>(15, 0.0f));
  save_checkpoint(path("more_state.safetensors"), adam.store(), &*adam.opt, {});
  EXPECT_CONTAINS(error_of([&] { load_checkpoint(path("more_state.safetensors"), other.store(), &*other.opt); }),
                  "does not match the optimizer state of the model: unexpected state/sgd.momentum_buffer/lin0.bias");
}

MlpConfig small_mlp() {  // tests/trainers/mlp_test.cpp's
  MlpConfig c;
  c.hidden = 32;
  c.batch = 32;
  c.samples = 512;
  c.lr = 1e-2f;
  c.seed = 3;
  return c;
}

TEST_F(MlpCheckpointTest, ResumingGivesBitIdenticalLosses) {
  MlpConfig c = small_mlp();
  c.steps = 40;
  const MlpResult straight = train_mlp(test::device(), c);
  ASSERT_EQ(straight.losses.size(), 40u);

  // 512 samples / batch 32: step 16 ends an epoch, step 20 is inside the second.
  for (int split : {16, 20}) {
    MlpConfig first = c;
    first.steps = split;
    first.checkpoint = path("mlp.safetensors");
    first.checkpoint_every = 7;  // overwritten by later ones; the last is at `split`
    const MlpResult head = train_mlp(test::device(), first);
    MlpConfig rest = c;
    rest.resume = first.checkpoint;
    const MlpResult tail = train_mlp(test::device(), rest);
    EXPECT_EQ(tail.first_step, split);

    std::vector<float> losses = head.losses;
    losses.insert(losses.end(), tail.losses.begin(), tail.losses.end());
    ASSERT_EQ(losses.size(), straight.losses.size()) << "split " << split;
    for (size_t i = 0; i < losses.size(); ++i)
      ASSERT_EQ(std::memcmp(&losses[i], &straight.losses[i], sizeof(float)), 0)
          << "split " << split << ", step " << i << ": " << losses[i] << " vs " << straight.losses[i];
  }
}

TEST_F(MlpCheckpointTest, ResumingChecksTheConfig) {
  MlpConfig c = small_mlp();
  c.steps = 5;
  c.checkpoint = path("mlp.safetensors");
  train_mlp(test::device(), c);

  MlpConfig wider = c;
  wider.checkpoint.clear();
  wider.resume = c.checkpoint;
  wider.steps = 10;
  wider.hidden = 48;
  wider.lr = 0.5f;
  EXPECT_CONTAINS(error_of([&] { train_mlp(test::device(), wider); }),
                  "checkpoint '" + c.checkpoint +
                      "' was written with a different config: hidden: 32 in the checkpoint, "
                      "48 now; lr: 0.009999999776482582 in the checkpoint, 0.5 now");

  MlpConfig done = c;
  done.resume = c.checkpoint;
  EXPECT_CONTAINS(error_of([&] { train_mlp(test::device(), done); }),
                  "is at step 5; --steps 5 (the total) leaves nothing to train");
}

}  // namespace
}  // namespace vkp
