// ResNet50 with BN folded into its convs (ResNet50Config::fold_batch_norm) against the unfolded eval-mode model.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "models/resnet50.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"
#include "trainers/io/checkpoint.h"

namespace vkp {
namespace {

const Shape kInput = {2, 3, 40, 24};  // odd sizes: 40 -> 20 -> 10 -> 5 -> 3 -> 2, 24 -> 12 -> 6 -> 3 -> 2 -> 1

struct ForwardRun {
  std::vector<std::pair<std::string, std::vector<float>>> stages;
  HostTensors weights;  // the store's values after the run
};

// Eval forward of every stage; `set_weights` may overwrite the store's values before the run.
template <typename SetWeights>
ForwardRun run_resnet50(bool fold, const std::vector<float>& image, SetWeights&& set_weights) {
  auto store = std::make_shared<ParameterStore>(5);
  Graph g(test::device(), Graph::Mode::Capture, store);
  g.training = false;
  auto named =
      build_resnet50(g, g.constant("image", kInput, image), {.num_classes = 10, .fold_batch_norm = fold}).named();
  for (const auto& [name, t] : named) g.retain(t);
  CompiledStep step = g.compile();
  set_weights(*store);
  step.run();
  ForwardRun r;
  for (const auto& [name, t] : named) r.stages.emplace_back(name, step.read(t));
  for (size_t i = 0; i < store->entries().size(); ++i)
    r.weights[store->entry(int(i)).name] = {store->entry(int(i)).shape, store->read_values(int(i))};
  return r;
}

TEST(ResNet50Fold, FoldedForwardEqualsUnfoldedEval) {
  const std::vector<float> image = test::random_floats(size_t(numel(kInput)), 21);
  // BN statistics away from their initial (0, 1) and identity affine, so that folding has something to fold.
  ForwardRun unfolded = run_resnet50(false, image, [](ParameterStore& store) {
    for (size_t i = 0; i < store.entries().size(); ++i) {
      const auto& e = store.entry(int(i));
      uint64_t seed = 100 + i;
      if (e.name.ends_with(".running_mean") || e.name.ends_with(".bias"))
        store.write_values(int(i), test::random_floats(size_t(e.numel), seed, -0.3, 0.3));
      else if (e.name.ends_with(".running_var") || (e.shape.size() == 1 && e.name.ends_with(".weight")))
        store.write_values(int(i), test::random_floats(size_t(e.numel), seed, 0.5, 1.5));
    }
  });
  HostTensors folded_weights = fold_resnet50_batch_norm(unfolded.weights);
  // 53 convs, each gaining a bias; fc's weight and bias copied; no BN tensor left.
  EXPECT_EQ(folded_weights.size(), 53u * 2 + 2);
  EXPECT_TRUE(folded_weights.count("layer2.0.downsample.0.bias"));
  EXPECT_TRUE(folded_weights.count("layer4.2.conv3.bias"));
  EXPECT_FALSE(folded_weights.count("bn1.weight"));
  EXPECT_FALSE(folded_weights.count("layer1.0.downsample.1.running_var"));

  ForwardRun folded = run_resnet50(true, image, [&](ParameterStore& store) {
    SafeTensorsFile file;
    for (const auto& [name, t] : folded_weights) file.tensors[name] = SafeTensor::from_f32(t.shape, t.values);
    LoadReport report = load_parameters(store, file);  // strict: exactly the folded model's parameters
    EXPECT_TRUE(report.complete()) << report.problems();
  });

  ASSERT_EQ(folded.stages.size(), unfolded.stages.size());
  for (size_t s = 0; s < folded.stages.size(); ++s) {
    const auto& [name, want] = unfolded.stages[s];
    const std::vector<float>& got = folded.stages[s].second;
    ASSERT_EQ(got.size(), want.size()) << name;
    double scale = 0, error = 0;
    for (size_t i = 0; i < want.size(); ++i) {
      scale = std::max(scale, std::abs(double(want[i])));
      error = std::max(error, std::abs(double(got[i]) - double(want[i])));
    }
    ASSERT_GT(scale, 0.0) << name;
    EXPECT_LT(error / scale, 1e-5) << name << ": max |folded - unfolded| " << error << ", max |unfolded| " << scale;
  }
}

TEST(ResNet50Fold, ErrorsNameTheTensor) {
  HostTensors w = {{"layer1.0.bn2.weight", {{2}, {1, 1}}},
                   {"layer1.0.bn2.bias", {{2}, {0, 0}}},
                   {"layer1.0.bn2.running_mean", {{2}, {0, 0}}},
                   {"layer1.0.bn2.running_var", {{2}, {1, 1}}}};
  test::expect_error([&] { fold_resnet50_batch_norm(w); }, {"layer1.0.conv2.weight", "layer1.0.bn2"});
  w["layer1.0.conv2.weight"] = {{2, 1, 1, 1}, {2, 3}};
  HostTensors folded = fold_resnet50_batch_norm(w);
  EXPECT_EQ(folded.size(), 2u);
  EXPECT_EQ(folded.at("layer1.0.conv2.bias").shape, (Shape{2}));

  Graph g(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(1));
  g.training = true;
  test::expect_error(
      [&] {
        build_resnet50(g, g.input("image", {1, 3, 32, 32}), {.fold_batch_norm = true});
      },
      {"fold_batch_norm", "evaluation"});
}

}  // namespace
}  // namespace vkp
