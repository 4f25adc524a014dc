// `vkpose run` through its function: safetensors in, stage outputs and gradients out.
#include "trainers/tools/run_model.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "test_support.h"
#include "trainers/io/checkpoint.h"
#include "trainers/io/safetensors.h"

namespace vkp {
namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("vkpose_run_test_" + std::to_string(getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

const Vgg19Config kNarrowVgg{.num_classes = 10, .width_divisor = 16, .classifier_width = 32};

void write_input(const std::string& path, const std::string& tensor, const Shape& shape, uint64_t seed) {
  SafeTensorsFile f;
  f.tensors[tensor] = SafeTensor::from_f32(shape, test::random_floats(size_t(numel(shape)), seed));
  f.write(path);
}

TEST(RunCommand, Vgg19WeightsInOutputsAndGradientsOut) {
  TempDir dir;
  const Shape shape = {1, 3, 32, 32};
  write_input(dir.file("x.safetensors"), "image", shape, 11);  // the only tensor: its name does not matter

  // The reference: the same narrow VGG over a store of another seed, whose weights the run loads.
  Graph ref(test::device(), Graph::Mode::Capture, std::make_shared<ParameterStore>(7));
  ref.training = false;
  Vgg19Config c = kNarrowVgg;
  c.stop_after = Vgg19Stage::Fc7;
  SafeTensor input = SafeTensorsFile::read(dir.file("x.safetensors")).tensors.at("image");
  Vgg19Outputs expected = build_vgg19(ref, ref.constant("input", shape, input.to_f32()), c);
  ref.retain(expected.fc7);
  CompiledStep ref_step = ref.compile();
  ref_step.run();
  save_parameters(ref.parameters(), dir.file("w.safetensors"));

  RunModelOptions o{.model = "vgg19",
                    .weights_path = dir.file("w.safetensors"),
                    .input_path = dir.file("x.safetensors"),
                    .output_path = dir.file("y.safetensors"),
                    .stage = "fc7",
                    .grad_of = "fc7",
                    .vgg19 = kNarrowVgg};
  RunModelReport report = run_model(test::device(), o);
  EXPECT_FALSE(report.random_init);
  SafeTensorsFile y = SafeTensorsFile::read(o.output_path);
  EXPECT_TRUE(y.tensors.count("features"));
  EXPECT_TRUE(y.tensors.count("fc6"));
  EXPECT_FALSE(y.tensors.count("logits"));
  ASSERT_TRUE(y.tensors.count("fc7"));
  std::vector<float> fc7 = y.tensors.at("fc7").to_f32(), want = ref_step.read(expected.fc7);
  ASSERT_EQ(fc7.size(), want.size());
  for (size_t i = 0; i < fc7.size(); ++i) EXPECT_NEAR(fc7[i], want[i], 1e-5 + 1e-4 * std::abs(want[i])) << i;

  ASSERT_TRUE(y.tensors.count("grad/input"));
  EXPECT_EQ(y.tensors.at("grad/input").shape, shape);
  EXPECT_EQ(y.tensors.at("grad/features.0.weight").shape, (Shape{4, 3, 3, 3}));
  EXPECT_EQ(y.tensors.at("grad/classifier.3.bias").shape, (Shape{32}));
  // d sum(fc7) / d b7 = 1 where the fc7 unit is active (after its ReLU), 0 elsewhere.
  std::vector<float> grad_b7 = y.tensors.at("grad/classifier.3.bias").to_f32();
  for (size_t i = 0; i < grad_b7.size(); ++i) EXPECT_FLOAT_EQ(grad_b7[i], fc7[i] > 0 ? 1.0f : 0.0f) << i;
}

TEST(RunCommand, ResNet50RandomInitUpToLayer1) {
  TempDir dir;
  write_input(dir.file("x.safetensors"), "input", {1, 3, 32, 32}, 3);
  RunModelOptions o{.model = "resnet50",
                    .input_path = dir.file("x.safetensors"),
                    .output_path = dir.file("y.safetensors"),
                    .stage = "layer1"};
  RunModelReport report = run_model(test::device(), o);
  EXPECT_TRUE(report.random_init);
  EXPECT_EQ(report.written, (std::vector<std::string>{"stem", "layer1"}));
  SafeTensorsFile y = SafeTensorsFile::read(o.output_path);
  EXPECT_EQ(y.tensors.at("layer1").shape, (Shape{1, 256, 8, 8}));
  EXPECT_EQ(y.metadata.at("weights"), "random init (seed 0)");
}

TEST(RunCommand, ErrorsNameTheFileAndTensor) {
  TempDir dir;
  SafeTensorsFile two;
  two.tensors["a"] = SafeTensor::from_f32({1, 3, 32, 32}, std::vector<float>(3 * 32 * 32));
  two.tensors["b"] = two.tensors["a"];
  two.write(dir.file("two.safetensors"));
  RunModelOptions o{.model = "vgg19",
                    .input_path = dir.file("two.safetensors"),
                    .output_path = dir.file("y.safetensors"),
                    .vgg19 = kNarrowVgg};
  test::expect_error([&] { run_model(test::device(), o); }, {dir.file("two.safetensors"), "'input'"});

  write_input(dir.file("gray.safetensors"), "input", {1, 1, 32, 32}, 1);
  o.input_path = dir.file("gray.safetensors");
  test::expect_error([&] { run_model(test::device(), o); },
                        {"'input'", dir.file("gray.safetensors"), "[1, 1, 32, 32]"});

  // Weights of another width: every mismatch is named, with the file.
  write_input(dir.file("x.safetensors"), "input", {1, 3, 32, 32}, 1);
  SafeTensorsFile wrong;
  wrong.tensors["features.0.weight"] = SafeTensor::from_f32({8, 3, 3, 3}, std::vector<float>(8 * 27));
  wrong.write(dir.file("w.safetensors"));
  o.input_path = dir.file("x.safetensors");
  o.weights_path = dir.file("w.safetensors");
  o.stage = "features";
  test::expect_error([&] { run_model(test::device(), o); },
                        {dir.file("w.safetensors"), "features.0.weight", "missing"});
  o.weights_path.clear();
  o.grad_of = "logits";
  test::expect_error([&] { run_model(test::device(), o); }, {"--grad-of 'logits'"});
}

}  // namespace
}  // namespace vkp
