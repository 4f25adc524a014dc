// `vkpose train camera-pose --data DIR`: the camera-pose CNN paper (VGG19 fc7 -> LSA -> two small CNNs) on a Cambridge
// Landmarks scene directory (dataset_train.txt, dataset_test.txt, images), real or from `vkpose synth landmarks`.
// Validation: chunks of consecutive training images of each sequence, never trained on; the test list is read after
// training.
#include <fmt/ranges.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>

#include "data/cambridge.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/distributed_options.h"
#include "trainers/cli/option_checks.h"
#include "trainers/cli/validation_options.h"
#include "trainers/relocalization/camera_pose.h"
#include "trainers/tools/sweep.h"

namespace vkp::cli {

namespace {

struct CameraPoseOptions {
  std::string data, device, vgg_weights, model, predictions, optimizer, activation, metrics;
  bool demo = false;
  int epochs = 0, batch = 0, image_size = 0, max_train = 0, vgg_finetune_epochs = -1;
  double vgg_finetune_lr = 0;
  int64_t components = 0, vgg_width_divisor = 0, classifier_width = 0;
  double lr = 0;
  uint64_t seed = 1;
  ValidationCarve validation;
};

std::vector<CameraPoseLabel> labels_of(const std::vector<cambridge::Frame>& frames) {
  std::vector<CameraPoseLabel> labels;
  for (const auto& f : frames) labels.push_back({f.position_m, f.q});
  return labels;
}

Activation parse_head_activation(const std::string& name) {
  if (name == "tanh") return Activation::Tanh;
  if (name == "linear") return Activation::None;
  if (name == "relu") return Activation::ReLU;
  fail("train camera-pose: --activation '{}' is not one of tanh, linear, relu", name);
}

void run(const CameraPoseOptions& o) {
  CameraPoseCnnConfig c = o.demo ? CameraPoseCnnConfig::demo() : CameraPoseCnnConfig{};
  if (o.epochs > 0) c.epochs = o.epochs;
  if (o.batch > 0) c.batch = o.batch;
  if (o.image_size > 0) c.image_size = o.image_size;
  if (o.components > 0) c.lsa.components = o.components;
  if (o.vgg_width_divisor > 0) c.vgg.width_divisor = o.vgg_width_divisor;
  if (o.classifier_width > 0) c.vgg.classifier_width = o.classifier_width;
  if (o.lr > 0) c.lr = o.lr;
  if (o.vgg_finetune_epochs >= 0) c.vgg_finetune.epochs = o.vgg_finetune_epochs;
  if (o.vgg_finetune_lr > 0) c.vgg_finetune.lr = o.vgg_finetune_lr;
  if (!o.optimizer.empty()) c.optimizer = parse_optimizer(o.optimizer);
  if (!o.activation.empty()) c.rotation.activation = c.translation.activation = parse_head_activation(o.activation);
  c.seed = o.seed;
  c.lsa.seed = o.seed;

  namespace fs = std::filesystem;
  const fs::path root(o.data);
  // Only dataset_train.txt now: the test list and its images are read once training is over.
  auto listed =
      evenly_spread(cambridge::read_frames((root / "dataset_train.txt").string()), size_t(std::max(0, o.max_train)));
  std::vector<std::string> listed_images;
  for (const auto& f : listed) listed_images.push_back(f.image);
  const std::vector<bool> held = carve_image_sequences(listed_images, o.validation);
  std::vector<cambridge::Frame> train_frames, val_frames;
  for (size_t i = 0; i < listed.size(); ++i) (held[i] ? val_frames : train_frames).push_back(listed[i]);
  if (train_frames.empty()) fail("train camera-pose: '{}' has no training frames", o.data);

  auto device = Device::open({.selector = o.device});
  fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
  print_data_parallel(c.batch);
  fmt::print(
      "camera-pose ({} config): {} train / {} validation images ({:g}% of dataset_train.txt in chunks of {} "
      "consecutive images of a sequence, never trained on) at {}x{}, VGG19 widths /{} classifier {}{}\n",
      o.demo ? "demo" : "paper", train_frames.size(), val_frames.size(), 100 * o.validation.fraction,
      o.validation.chunk, c.image_size, c.image_size, c.vgg.width_divisor, c.vgg.classifier_width,
      o.vgg_weights.empty() ? " (random init: no --vgg-weights)" : "");
  if (c.vgg_finetune.epochs > 0)
    fmt::print(
        "vgg19 fine-tuned on the training poses first: {} epochs, Adam lr {}, batch {} (the paper keeps "
        "ImageNet's VGG19 fixed: --vgg-finetune-epochs 0)\n",
        c.vgg_finetune.epochs, c.vgg_finetune.lr, c.vgg_finetune.batch);
  fmt::print("regressors: rotation filters {}, translation filters {}, {} {} lr {}, batch {}, {} epochs\n",
             fmt::join(c.rotation.filters, ","), fmt::join(c.translation.filters, ","),
             activation_name(c.rotation.activation), optimizer_name(c.optimizer), c.lr, c.batch, c.epochs);
  std::fflush(stdout);

  auto paths = [&](const std::vector<cambridge::Frame>& frames) {
    std::vector<std::string> out;
    for (const auto& f : frames) out.push_back((root / f.image).string());
    return out;
  };
  auto start = std::chrono::steady_clock::now();
  auto report = [&](const char* what) {
    return [&, what](size_t done, size_t total) {
      if (done == total || done % 64 < size_t(c.feature_batch))
        fmt::print("vgg19 fc7 ({}): {}/{} images, {:.1f} s\n", what, done, total,
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      std::fflush(stdout);
    };
  };
  const auto train_labels = labels_of(train_frames), val_labels = labels_of(val_frames);
  const int finetune_every = std::max(1, c.vgg_finetune.epochs / 10);
  auto vgg = prepare_vgg19(device, c, paths(train_frames), train_labels, o.vgg_weights, [&](const VggFinetuneEpoch& e) {
    if (e.epoch == 1 || e.epoch % finetune_every == 0 || e.epoch == c.vgg_finetune.epochs) {
      fmt::print("vgg19 fine-tuning epoch {:>3}  loss {:.5f}  {:.1f} s\n", e.epoch, e.loss, e.seconds);
      std::fflush(stdout);
    }
  });
  std::vector<float> train_features = extract_vgg19_fc7(device, c, vgg, paths(train_frames), report("train"));
  CameraPoseValidation validation;
  validation.labels = val_labels;
  if (!val_frames.empty())
    validation.features = extract_vgg19_fc7(device, c, vgg, paths(val_frames), report("validation"));
  const int64_t dim = int64_t(train_features.size() / train_frames.size());

  std::vector<cambridge::Frame> test_frames;
  auto read_test_features = [&] {  // after training: the test list, its images, their features
    test_frames = cambridge::read_frames((root / "dataset_test.txt").string());
    if (test_frames.empty()) fail("train camera-pose: '{}' has no test frames", o.data);
    return extract_vgg19_fc7(device, c, vgg, paths(test_frames), report("test"));
  };
  const int every = std::max(1, c.epochs / 20);
  CameraPoseTrainResult r = train_camera_pose(
      device, c, train_features, dim, train_labels, validation, read_test_features, o.model,
      [&](const CameraPoseEpoch& e) {
        if (e.epoch == 1 || e.epoch % every == 0 || e.epoch == c.epochs) {
          fmt::print("epoch {:>4}  loss rotation {:.5f}  translation {:.5f}  validation {:.5f} / {:.5f}  {:.1f} s\n",
                     e.epoch, e.rotation_loss, e.translation_loss, e.val_rotation_loss, e.val_translation_loss,
                     e.seconds);
          std::fflush(stdout);
        }
      },
      c.vgg_finetune.epochs > 0 ? vgg.get() : nullptr);
  fmt::print("lsa: {} -> {} components ({} requested) in {:.2f} s; {} steps/epoch of batch {}; training {:.1f} s\n",
             dim, r.lsa.components, c.lsa.components, r.lsa_seconds, r.steps_per_epoch, r.batch, r.train_seconds);

  std::map<std::string, double> metrics;
  if (!val_frames.empty())
    metrics =
        report_relocalization("validation", "camera-pose CNN", val_labels, r.val_predictions, train_labels, "val_");
  fmt::print("the last epoch's weights (no epoch is selected), test scored once:\n");
  metrics.merge(
      report_relocalization("test", "camera-pose CNN", labels_of(test_frames), r.predictions, train_labels, "test_"));
  if (!World::get().root()) return;  // rank 0 writes
  if (!o.metrics.empty()) write_run_metrics(o.metrics, metrics);
  if (!o.predictions.empty()) {
    std::vector<cambridge::Frame> out = test_frames;
    for (size_t i = 0; i < out.size(); ++i) {
      out[i].position_m = r.predictions[i].position_m;
      out[i].q = r.predictions[i].q;
    }
    cambridge::write_frames(o.predictions, out);
    fmt::print("predictions: {} (score with `vkpose eval relocalization`)\n", o.predictions);
  }
  if (!o.model.empty()) fmt::print("model: {}\n", o.model);
}

}  // namespace

void register_train_camera_pose(CLI::App& train) {
  auto* cmd = train.add_subcommand("camera-pose",
                                   "Camera pose by CNN (Wattanacheep & Chitsobhuk): VGG19 fc7 -> LSA -> rotation and "
                                   "translation CNNs on a Cambridge Landmarks scene");
  static CameraPoseOptions o;
  cmd->add_option("--metrics", o.metrics, "Write the final figures here as JSON (what `vkpose sweep` ranks)")
      ->check(output_file());
  cmd->add_option("--data", o.data, "Scene directory (dataset_train.txt, dataset_test.txt, images)")->required();
  cmd->add_flag(
      "--demo", o.demo,
      "Reduced config for lavapipe: 64x64 images, VGG widths /8 fine-tuned 30 epochs, narrow CNNs, 150 epochs");
  cmd->add_option("--epochs", o.epochs, "Epochs (paper 500)")->check(CLI::PositiveNumber);
  cmd->add_option("--batch", o.batch, "Batch size (paper 32)")->check(CLI::PositiveNumber);
  cmd->add_option("--lr", o.lr, "Learning rate (1e-3)")->check(CLI::PositiveNumber);
  cmd->add_option("--optimizer", o.optimizer, "adam (paper), adadelta, sgd, adamw, nadam");
  cmd->add_option("--activation", o.activation, "CNN activation: tanh (default), linear, relu");
  cmd->add_option("--image-size", o.image_size, "Square VGG19 input (paper 224)")->check(CLI::PositiveNumber);
  cmd->add_option("--components", o.components, "LSA components (paper 1000)")->check(CLI::PositiveNumber);
  cmd->add_option("--vgg-width-divisor", o.vgg_width_divisor,
                  "VGG19 with every convolution's width divided by this (paper 1, demo 8)")
      ->check(CLI::IsMember({1, 2, 4, 8, 16}));
  cmd->add_option("--classifier-width", o.classifier_width, "fc6 / fc7 outputs (paper 4096, demo 512)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--vgg-finetune-epochs", o.vgg_finetune_epochs,
                  "Train VGG19 on the training poses this many epochs before extracting fc7 (paper 0: fixed ImageNet "
                  "features; demo 30)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--vgg-finetune-lr", o.vgg_finetune_lr, "Adam learning rate of the VGG19 fine-tuning (1e-4)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--max-train", o.max_train, "Use at most N training images (evenly spread; validation included)")
      ->check(CLI::NonNegativeNumber);
  add_validation_carve_options(*cmd, o.validation, "images");
  cmd->add_option("--vgg-weights", o.vgg_weights, "torchvision vgg19 weights (safetensors); else random init");
  cmd->add_option("--model", o.model,
                  "Write the trained model (LSA + both CNNs, a fine-tuned VGG19 too) here (safetensors)")
      ->check(output_file());
  cmd->add_option("--predictions", o.predictions, "Write test predictions in dataset_test.txt's format");
  cmd->add_option("--seed", o.seed, "Seed (initialization, order, LSA sketch)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--device", o.device, "Device index or name substring");
  add_distributed_options(*cmd);
  cmd->callback([] { run(o); });
}

}  // namespace vkp::cli
