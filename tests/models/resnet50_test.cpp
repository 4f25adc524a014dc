// ResNet50 against torchvision's resnet50: parameter names and shapes, stage shapes, early stops.
#include "models/resnet50.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp {
namespace {

// A capture graph over its own store: building it declares parameters but allocates nothing until compile().
std::unique_ptr<Graph> capture_graph() {
  auto g = std::make_unique<Graph>(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(1));
  g->training = false;
  return g;
}

std::map<std::string, Shape> declared_shapes(const Graph& g) {
  std::map<std::string, Shape> out;
  for (const auto& e : g.parameters().entries()) out[e.name] = e.shape;
  return out;
}

TEST(ResNet50, ParameterNamesAndShapesMatchTorchvision) {
  auto g = capture_graph();
  build_resnet50(*g, g->input("image", {1, 3, 224, 224}));
  auto shapes = declared_shapes(*g);
  // torchvision: 161 parameters (53 convs, 53 BNs x 2, fc x 2) and 106 running statistics.
  EXPECT_EQ(shapes.size(), 267u);
  int64_t trainable = 0;
  for (Tensor p : g->parameter_tensors())
    if (p.requires_grad()) trainable += p.numel();
  EXPECT_EQ(trainable, 25'557'032);  // sum(p.numel() for p in torchvision.models.resnet50().parameters())

  const std::map<std::string, Shape> expected = {
      {"conv1.weight", {64, 3, 7, 7}},
      {"bn1.weight", {64}},
      {"bn1.running_var", {64}},
      {"layer1.0.conv1.weight", {64, 64, 1, 1}},
      {"layer1.0.conv2.weight", {64, 64, 3, 3}},
      {"layer1.0.conv3.weight", {256, 64, 1, 1}},
      {"layer1.0.downsample.0.weight", {256, 64, 1, 1}},
      {"layer1.0.downsample.1.running_mean", {256}},
      {"layer1.2.bn3.bias", {256}},
      {"layer2.0.conv1.weight", {128, 256, 1, 1}},
      {"layer2.0.downsample.0.weight", {512, 256, 1, 1}},
      {"layer2.3.conv2.weight", {128, 128, 3, 3}},
      {"layer3.0.downsample.0.weight", {1024, 512, 1, 1}},
      {"layer3.5.conv3.weight", {1024, 256, 1, 1}},
      {"layer4.0.conv2.weight", {512, 512, 3, 3}},
      {"layer4.2.bn3.weight", {2048}},
      {"fc.weight", {1000, 2048}},
      {"fc.bias", {1000}},
  };
  for (const auto& [name, shape] : expected) {
    ASSERT_TRUE(shapes.count(name)) << name;
    EXPECT_EQ(shapes[name], shape) << name;
  }
  // Only the first block of each layer has a downsample; torchvision has no conv biases.
  EXPECT_FALSE(shapes.count("layer1.1.downsample.0.weight"));
  EXPECT_FALSE(shapes.count("conv1.bias"));
  EXPECT_FALSE(shapes.count("layer4.3.conv1.weight"));
}

TEST(ResNet50, StageShapesAt64) {
  auto g = capture_graph();
  ResNet50Outputs out = build_resnet50(*g, g->constant("image", {1, 3, 64, 64}, test::random_floats(3 * 64 * 64, 5)),
                                       {.num_classes = 10});
  const std::map<std::string, Shape> expected = {{"stem", {1, 64, 16, 16}},   {"layer1", {1, 256, 16, 16}},
                                                 {"layer2", {1, 512, 8, 8}},  {"layer3", {1, 1024, 4, 4}},
                                                 {"layer4", {1, 2048, 2, 2}}, {"pooled", {1, 2048}},
                                                 {"logits", {1, 10}}};
  auto named = out.named();
  ASSERT_EQ(named.size(), expected.size());
  for (const auto& [name, t] : named) {
    EXPECT_EQ(t.shape(), expected.at(name)) << name;
    g->retain(t);
  }
  CompiledStep step = g->compile();
  step.run();
  std::vector<float> logits = step.read(out.logits);
  for (float v : logits) ASSERT_TRUE(std::isfinite(v));
  // Eval-mode BN with fresh running statistics (0, 1) is near identity; with kaiming init the activations stay O(1).
  std::vector<float> pooled = step.read(out.pooled);
  double mean = 0;
  for (float v : pooled) mean += v / double(pooled.size());
  EXPECT_GT(mean, 0.0);  // after the last ReLU
}

TEST(ResNet50, Layer3StopDoesNotBuildLayer4) {
  auto g = capture_graph();
  ResNet50Outputs out = build_resnet50(*g, g->input("image", {2, 3, 64, 64}), {.stop_after = ResNet50Stage::Layer3});
  EXPECT_TRUE(out.layer3.valid());
  EXPECT_EQ(out.layer3.shape(), (Shape{2, 1024, 4, 4}));
  EXPECT_FALSE(out.layer4.valid());
  EXPECT_FALSE(out.pooled.valid());
  EXPECT_FALSE(out.logits.valid());
  EXPECT_EQ(out.named().back().first, "layer3");
  for (const auto& e : g->parameters().entries()) {
    EXPECT_FALSE(e.name.starts_with("layer4.")) << e.name;
    EXPECT_FALSE(e.name.starts_with("fc.")) << e.name;
  }
}

TEST(ResNet50, WidthDivisorDividesEveryWidthAndKeepsTheNames) {
  auto full = capture_graph(), reduced = capture_graph();
  build_resnet50(*full, full->input("image", {1, 3, 64, 64}), {.num_classes = 10});
  ResNet50Outputs out = build_resnet50(*reduced, reduced->input("image", {1, 3, 64, 64}),
                                       {.num_classes = 10, .width_divisor = 4});
  EXPECT_EQ(out.stem.shape(), (Shape{1, 16, 16, 16}));
  EXPECT_EQ(out.layer3.shape(), (Shape{1, 256, 4, 4}));
  EXPECT_EQ(out.pooled.shape(), (Shape{1, 512}));
  // The same parameters, each conv's output and input channels a quarter (the image's 3 input channels and the
  // classes stay).
  const auto a = declared_shapes(*full), b = declared_shapes(*reduced);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [name, shape] : a) {
    ASSERT_TRUE(b.count(name)) << name;
    Shape expected = shape;
    if (name == "fc.weight") expected[1] /= 4;
    else if (name != "fc.bias" && !expected.empty()) expected[0] /= 4;
    if (expected.size() == 4 && name != "conv1.weight") expected[1] /= 4;
    EXPECT_EQ(b.at(name), expected) << name;
  }
  auto bad = capture_graph();
  EXPECT_THROW(build_resnet50(*bad, bad->input("image", {1, 3, 32, 32}), {.width_divisor = 3}), Error);
}

TEST(ResNet50, PrefixAndStageNames) {
  auto g = capture_graph();
  build_resnet50(*g, g->input("image", {1, 3, 32, 32}), {.stop_after = ResNet50Stage::Stem, .prefix = "backbone."});
  EXPECT_GE(g->parameters().find("backbone.conv1.weight"), 0);
  EXPECT_EQ(parse_resnet50_stage("layer2"), ResNet50Stage::Layer2);
  EXPECT_FALSE(parse_resnet50_stage("layer5").has_value());
}

}  // namespace
}  // namespace vkp
