// `vkpose train event-pose --data DIR [--split random|novel]`: the event-camera pose paper (ResNet50 -> transformer
// encoder -> bilinear pooling -> FC) on one Event Camera Dataset sequence, real or from `vkpose synth events`.
#include <CLI/CLI.hpp>

#include "data/event_camera.h"
#include "data/event_image.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/distributed_options.h"
#include "trainers/cli/option_checks.h"
#include "trainers/cli/validation_options.h"
#include "trainers/relocalization/event_pose.h"
#include "trainers/tools/sweep.h"

namespace vkp::cli {

namespace {

struct EventPoseOptions {
  std::string data, device, split = "random", rotation, predictions, metrics;
  bool demo = false;
  int epochs = 0, batch = 0, image_size = 0, width_divisor = 0;
  double lr = 0;
  uint64_t seed = 1;
  ValidationCarve validation;
};

void run(const EventPoseOptions& o) {
  EventPoseTransformerConfig c = o.demo ? EventPoseTransformerConfig::demo() : EventPoseTransformerConfig{};
  if (o.epochs > 0) c.epochs = o.epochs;
  if (o.batch > 0) c.batch = o.batch;
  if (o.image_size > 0) c.image_size = o.image_size;
  if (o.lr > 0) c.lr = o.lr;
  if (o.width_divisor > 0) c.backbone.width_divisor = o.width_divisor;
  if (o.rotation == "quaternion")
    c.rotation = RotationHead::Quaternion;
  else if (o.rotation == "euler")
    c.rotation = RotationHead::Euler;
  else if (!o.rotation.empty())
    fail("train event-pose: --rotation '{}' is not euler or quaternion", o.rotation);
  c.seed = o.seed;

  EventPoseSamples samples = load_event_pose_samples(o.data, c.image_size);
  data::Split split;
  if (o.split == "random")
    split = data::random_split(samples.labels.size(), c.seed);
  else if (o.split == "novel")
    split = data::novel_split(samples.labels.size());
  else
    fail("train event-pose: --split '{}' is not random or novel", o.split);

  auto device = Device::open({.selector = o.device});
  fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
  print_data_parallel(c.batch);
  fmt::print(
      "event-pose ({} config): {} event images {}x{}, {} split: {} train / {} test; backbone to {}{}, d_model {}, "
      "{} encoder layer(s), {} head\n",
      o.demo ? "demo" : "paper", samples.labels.size(), c.image_size, c.image_size, o.split, split.train.size(),
      split.test.size(), resnet50_stage_name(c.backbone.stop_after),
      c.backbone.width_divisor > 1 ? fmt::format(" (widths / {})", c.backbone.width_divisor) : "", c.d_model, c.layers,
      c.rotation == RotationHead::Euler ? "Euler" : "quaternion");
  fmt::print("Adam lr {} (ReduceLROnPlateau x0.1, patience {}), batch {}, {} epochs, MSE\n", c.lr, c.plateau_patience,
             c.batch, c.epochs);
  std::fflush(stdout);
  EventPoseTrainResult r = train_event_pose(
      device, c, samples, split.train, split.test,
      [](const EventPoseEpoch& e) {
        fmt::print("epoch {:>4}  loss {:.5f}  validation {:.5f}  lr {:.1e}  {:.1f} s\n", e.epoch, e.train_loss,
                   e.val_loss, e.lr, e.seconds);
        std::fflush(stdout);
      },
      o.validation);
  const double selected_val_loss = r.best_epoch > 0 ? r.epochs[size_t(r.best_epoch - 1)].val_loss : std::nan("");
  fmt::print(
      "{} train / {} validation samples ({:g}% of the training samples in chunks of {} consecutive ones, never "
      "trained on), {} steps/epoch of batch {}, training {:.1f} s; selected: epoch {} (lowest validation loss, "
      "{:.5f})\n",
      r.train_samples, r.val_samples, 100 * o.validation.fraction, o.validation.chunk, r.steps_per_epoch, r.batch,
      r.train_seconds, r.best_epoch, selected_val_loss);

  auto labels_at = [&](const std::vector<size_t>& indices) {
    std::vector<CameraPoseLabel> out;
    for (size_t i : indices) out.push_back(samples.labels[i]);
    return out;
  };
  const std::vector<CameraPoseLabel> train_labels = labels_at(r.train);
  std::map<std::string, double> metrics = report_relocalization(
      "validation", "event-pose transformer", labels_at(r.val), r.val_predictions, train_labels, "val_");
  fmt::print("test, scored once with epoch {}'s weights:\n", r.best_epoch);
  metrics.merge(report_relocalization("test", "event-pose transformer", labels_at(split.test), r.predictions,
                                      train_labels, "test_"));
  metrics["val_loss"] = selected_val_loss;
  metrics["best_epoch"] = double(r.best_epoch);
  if (!World::get().root()) return;  // rank 0 writes
  if (!o.metrics.empty()) write_run_metrics(o.metrics, metrics);
  if (!o.predictions.empty()) {
    std::vector<event_camera::StampedPose> out;
    for (size_t k = 0; k < split.test.size(); ++k)
      out.push_back({samples.t_s[split.test[k]], r.predictions[k].position_m, r.predictions[k].q});
    event_camera::write_groundtruth(o.predictions, out);
    fmt::print("predictions: {} (groundtruth.txt format; score with `vkpose eval relocalization`)\n", o.predictions);
  }
}

}  // namespace

void register_train_event_pose(CLI::App& train) {
  auto* cmd = train.add_subcommand("event-pose",
                                   "The event-camera pose transformer: ResNet50 -> transformer encoder -> bilinear "
                                   "pooling -> pose, on an event sequence");
  static EventPoseOptions o;
  cmd->add_option("--metrics", o.metrics, "Write the final figures here as JSON (what `vkpose sweep` ranks)")
      ->check(output_file());
  cmd->add_option("--data", o.data, "Sequence directory (events.txt, groundtruth.txt)")->required();
  cmd->add_option("--split", o.split, "random (shuffled 70/30) or novel (first 70% train)")->capture_default_str();
  cmd->add_flag("--demo", o.demo,
                "Reduced config for lavapipe: 64x64, quarter-width backbone to layer3, d_model 32, 50 epochs");
  cmd->add_option("--epochs", o.epochs, "Epochs (paper 100)")->check(CLI::PositiveNumber);
  cmd->add_option("--batch", o.batch, "Batch size (paper 32)")->check(CLI::PositiveNumber);
  cmd->add_option("--lr", o.lr, "Adam learning rate (paper 1e-4)")->check(CLI::PositiveNumber);
  cmd->add_option("--backbone-width-divisor", o.width_divisor,
                  "ResNet50 with every width divided by this (1, the default, is the paper's)")
      ->check(CLI::IsMember({1, 2, 4, 8, 16}));
  cmd->add_option("--rotation", o.rotation, "Rotation head: euler (paper) or quaternion");
  cmd->add_option("--image-size", o.image_size, "Square event image side (paper 224)")->check(CLI::PositiveNumber);
  cmd->add_option("--predictions", o.predictions, "Write test predictions in groundtruth.txt's format");
  add_validation_carve_options(*cmd, o.validation, "samples");
  cmd->add_option("--seed", o.seed, "Seed (initialization, split, order)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--device", o.device, "Device index or name substring");
  add_distributed_options(*cmd);
  cmd->callback([] { run(o); });
}

}  // namespace vkp::cli
