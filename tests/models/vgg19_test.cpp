// VGG19 against torchvision's vgg19: parameter names and shapes (declared only: 143.7M floats do not fit
// lavapipe's heap with everything else), and stage shapes on a narrow configuration.
#include "models/vgg19.h"

#include <gtest/gtest.h>

#include <array>
#include <map>

#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp {
namespace {

TEST(Vgg19, ParameterNamesAndShapesMatchTorchvision) {
  Graph g(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(1));
  g.training = false;
  build_vgg19(g, g.input("image", {1, 3, 224, 224}));
  std::map<std::string, Shape> shapes;
  int64_t total = 0;
  for (const auto& e : g.parameters().entries()) {
    shapes[e.name] = e.shape;
    total += e.numel;
  }
  EXPECT_EQ(total, 143'667'240);  // sum(p.numel() for p in torchvision.models.vgg19().parameters())

  // (index, in, out) of every conv in features.
  const std::vector<std::array<int64_t, 3>> convs = {{0, 3, 64},     {2, 64, 64},    {5, 64, 128},   {7, 128, 128},
                                                     {10, 128, 256}, {12, 256, 256}, {14, 256, 256}, {16, 256, 256},
                                                     {19, 256, 512}, {21, 512, 512}, {23, 512, 512}, {25, 512, 512},
                                                     {28, 512, 512}, {30, 512, 512}, {32, 512, 512}, {34, 512, 512}};
  std::map<std::string, Shape> expected = {{"classifier.0.weight", {4096, 25088}}, {"classifier.0.bias", {4096}},
                                           {"classifier.3.weight", {4096, 4096}},  {"classifier.3.bias", {4096}},
                                           {"classifier.6.weight", {1000, 4096}},  {"classifier.6.bias", {1000}}};
  for (const auto& [index, in, out] : convs) {
    std::string name = "features." + std::to_string(index);
    expected[name + ".weight"] = {out, in, 3, 3};
    expected[name + ".bias"] = {out};
  }
  EXPECT_EQ(shapes, expected);
}

TEST(Vgg19, StageShapesAt64OnANarrowConfig) {
  Graph g(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(1));
  g.training = false;
  Vgg19Config c{.num_classes = 10, .width_divisor = 8, .classifier_width = 64};
  Vgg19Outputs out = build_vgg19(g, g.constant("image", {1, 3, 64, 64}, test::random_floats(3 * 64 * 64, 5)), c);
  const std::map<std::string, Shape> expected = {
      {"features", {1, 64, 2, 2}}, {"fc6", {1, 64}}, {"fc7", {1, 64}}, {"logits", {1, 10}}};
  ASSERT_EQ(out.named().size(), expected.size());
  for (const auto& [name, t] : out.named()) {
    EXPECT_EQ(t.shape(), expected.at(name)) << name;
    g.retain(t);
  }
  EXPECT_EQ(g.parameters().entry(g.parameters().find("classifier.0.weight")).shape, (Shape{64, 64 * 49}));
  CompiledStep step = g.compile();
  step.run();
  for (float v : step.read(out.fc7)) EXPECT_GE(v, 0.0f);  // the feature is taken after the ReLU
}

TEST(Vgg19, Fc7StopDoesNotBuildTheLastClassifier) {
  Graph g(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(1));
  Vgg19Outputs out = build_vgg19(g, g.input("image", {1, 3, 32, 32}), {.stop_after = Vgg19Stage::Fc7});
  EXPECT_EQ(out.fc7.shape(), (Shape{1, 4096}));
  EXPECT_FALSE(out.logits.valid());
  EXPECT_LT(g.parameters().find("classifier.6.weight"), 0);
  EXPECT_THROW(build_vgg19(g, g.input("small", {1, 3, 16, 16})), Error);
}

}  // namespace
}  // namespace vkp
