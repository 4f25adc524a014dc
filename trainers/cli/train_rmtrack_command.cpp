// `vkpose train rmtrack`: RMTrack on a BOP-layout dataset with the renderer inside the recorded training step.
#include <fmt/ranges.h>

#include <CLI/CLI.hpp>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/distributed_options.h"
#include "trainers/cli/option_checks.h"
#include "trainers/cli/rmtrack_options.h"
#include "trainers/cli/validation_options.h"
#include "trainers/rmtrack/train.h"
#include "trainers/tools/sweep.h"

namespace vkp::cli {

void RmtrackTrainOptions::resolve_model() {
  config.model = preset == "paper" ? RmtrackConfig::paper() : RmtrackConfig::demo();
  if (depth > 0) config.model.vit.depth = depth;
  if (width > 0) {
    config.model.vit.width = width;
    config.model.vit.mlp_dim = 3 * width;
    config.model.vit.heads = std::max<int64_t>(1, width / 64);
  }
  if (input_size > 0) config.model.input_size = input_size;
  if (!stem_kernels.empty()) {
    if (stem_kernels.size() != 3)
      fail("--stem-kernels takes three kernel sides (conv1-3), not {}", stem_kernels.size());
    for (size_t i = 0; i < 3; ++i) config.model.stem_kernels[i] = stem_kernels[i];
  }
  if (pose_head == "patches") config.model.pose_from_patches = true;
  if (correlation > 0) config.model.correlation_displacement = correlation;
}

void add_rmtrack_train_options(CLI::App& cmd, RmtrackTrainOptions& o) {
  RmtrackTrainConfig& config = o.config;
  cmd.add_option("--model", o.preset, "Model size: demo (64x64, 2 x 128) or paper (112x112, 14 x 384)")
      ->check(CLI::IsMember({"demo", "paper"}))
      ->capture_default_str();
  cmd.add_option("--depth", o.depth, "Override the ViT depth")->check(CLI::PositiveNumber);
  cmd.add_option("--width", o.width, "Override the ViT width (MLP = 3 x width, 64-wide heads)")
      ->check(CLI::PositiveNumber);
  cmd.add_option("--input-size", o.input_size, "Override the crop side (multiple of 8)")->check(CLI::PositiveNumber);
  cmd.add_option("--stem-kernels", o.stem_kernels, "Override the stem's kernel sides, conv1-3 (odd; e.g. 7 5 3)")
      ->expected(3)
      ->check(CLI::PositiveNumber);
  cmd.add_option("--pose-head", o.pose_head,
                 "What the pose head reads: cls (the class token, the paper's) or patches (all patch tokens "
                 "flattened, so each patch's weights know its place in the crop)")
      ->check(CLI::IsMember({"cls", "patches"}))
      ->capture_default_str();
  cmd.add_option("--correlation", o.correlation,
                 "Cost-volume stem: compare the two images' conv2 features within +-D cells (+-4D crop pixels) and "
                 "embed the matching scores as the tokens (0: the paper's stem on the stacked images)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--batch", config.batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  cmd.add_option("--steps", config.steps, "Training steps (total, when resuming)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd.add_option("--lr", config.lr, "Adam learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  cmd.add_option("--lr-schedule", config.lr_schedule,
                 "cosine (warm-up, then half a cosine down to 1% of --lr) or constant (after the warm-up)")
      ->transform(CLI::CheckedTransformer(
          std::map<std::string, RmtrackTrainConfig::LrSchedule>{{"cosine", RmtrackTrainConfig::LrSchedule::Cosine},
                                                                {"constant", RmtrackTrainConfig::LrSchedule::Constant}},
          CLI::ignore_case))
      ->capture_default_str();
  cmd.add_option("--warmup-steps", config.warmup_steps, "Linear learning-rate warm-up steps")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--rotation-deg", config.perturbation.rotation_deg, "Perturbation: Euler angle sigma (deg)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--xy-m", config.perturbation.xy_m, "Perturbation: x, y sigma (m)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--z-m", config.perturbation.z_m, "Perturbation: z sigma (m)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--loss", config.loss,
                 "label (MSE on the relative-pose label, the paper's), point-matching (DeepIM's: model points moved by "
                 "the prediction vs the ground truth, in diameters) or both (their sum)")
      ->transform(
          CLI::CheckedTransformer(std::map<std::string, RmtrackLoss>{{"label", RmtrackLoss::Label},
                                                                     {"point-matching", RmtrackLoss::PointMatching},
                                                                     {"both", RmtrackLoss::Both}},
                                  CLI::ignore_case))
      ->capture_default_str();
  cmd.add_option("--loss-points", config.loss_points, "Model points per object of the point-matching loss")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd.add_option("--synthetic-fraction", config.synthetic_fraction,
                 "Share of samples whose frame is rendered in the step: the object at a random rotation, randomly lit, "
                 "over a random window of a dataset frame (0: dataset frames only, as the paper)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd.add_option("--crop-scale", config.crop_scale, "Crop side / projected object diameter")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd.add_flag("!--annotated-target", config.symmetric_target,
               "For symmetric objects, train towards the ground truth as annotated, not its symmetric equivalent "
               "closest to the perturbed pose (the default: the images show no rotation about a symmetry axis)");
  cmd.add_option("--flow-loss-weight", config.flow_loss_weight,
                 "Weight of DeepIM's auxiliary flow loss: a flow head on the patch tokens learns the optical flow of "
                 "the rendering's object pixels to the frame (from the renderer's object coordinates); 0: none, as "
                 "the paper")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--render-loss-weight", config.render_loss_weight,
                 "Weight of a self-supervised render-and-compare term (not in the paper): the predicted pose rendered "
                 "through the differentiable renderer and compared with the frame crop; 0: none")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--min-visib", config.min_visib_fract, "Skip instances less visible than this")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd.add_option("--seed", config.seed, "Seed for initialization, sampling and perturbations")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
}

void print_rmtrack_train_setup(const RmtrackTrainConfig& config) {
  const RmtrackConfig& m = config.model;
  fmt::print(
      "rmtrack: {}x{} crops, stem {}-{}-{} (kernels {}-{}-{}{}), ViT depth {} width {} MLP {} heads {}, pose head on "
      "{}; batch {}, {} steps, Adam lr {}\n",
      m.input_size, m.input_size, m.stem_channels[0], m.stem_channels[1], m.vit.width, m.stem_kernels[0],
      m.stem_kernels[1], m.stem_kernels[2],
      m.cost_volume() ? fmt::format("; cost volume +-{}", m.correlation_displacement) : "", m.vit.depth, m.vit.width,
      m.vit.mlp_dim, m.vit.heads, m.pose_from_patches ? "the patch tokens" : "the class token", config.batch,
      config.steps, config.lr);
  fmt::print(
      "perturbation: rotation {} deg, xy {} m, z {} m; crop scale {}; loss {}{}{}; synthetic frames {:.0f}%; target of "
      "symmetric objects: {}\n",
      config.perturbation.rotation_deg, config.perturbation.xy_m, config.perturbation.z_m, config.crop_scale,
      rmtrack_loss_name(config.loss),
      config.flow_loss_weight > 0 ? fmt::format(" + {} x flow", config.flow_loss_weight) : "",
      config.render_loss_weight > 0 ? fmt::format(" + {} x render-and-compare", config.render_loss_weight) : "",
      100 * config.synthetic_fraction, config.symmetric_target ? "the closest symmetric equivalent" : "as annotated");
}

void register_train_rmtrack(CLI::App& train) {
  auto* cmd = train.add_subcommand(
      "rmtrack", "Train RMTrack (render at a perturbed pose, crop, ViT, relative-pose loss, Adam: one recorded step)");
  static RmtrackTrainOptions options;
  static RmtrackTrainConfig& config = options.config;
  static std::string device_selector, metrics;
  cmd->add_option("--dataset", config.dataset, "BOP-layout dataset root")->required();
  cmd->add_option("--split", config.split, "Training split")->capture_default_str();
  cmd->add_option("--scenes", config.scenes, "Training scene ids (default: all of the split)")
      ->delimiter(',')
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--val-split", config.val_split,
                  "Split of --val-scenes (default: the training split, whose other scenes then train); not the split "
                  "you report test results on");
  cmd->add_option("--val-scenes", config.val_scenes, "Held-out scene ids for validation")
      ->delimiter(',')
      ->check(CLI::NonNegativeNumber);
  add_validation_carve_options(*cmd, config.val_carve, "images");
  cmd->get_option("--val-fraction")
      ->description(
          "Without --val-scenes: share of the training images held out for validation in chunks of consecutive images "
          "of a scene, never trained on (0: no validation)");
  cmd->add_option("--val-frames", config.val_frames, "Held-out samples per validation")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--val-every", config.val_every, "Steps between validations (0: only at the end)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  add_rmtrack_train_options(*cmd, options);
  cmd->add_option("--dump-inputs", config.dump_inputs_dir,
                  "Write the first step's network inputs (frame crop | rendering) as PNGs to this directory")
      ->check(output_dir());
  cmd->add_option("--export-samples", config.export_samples,
                  "Append every step's frame crops, renderings (float32 [B, 3, S, S] each) and labels (float32 [B, 6]) "
                  "to this file, to train another implementation on the same stream "
                  "(scripts/rmtrack_torch_reference.py)")
      ->check(output_file());
  cmd->add_flag("--profile", config.profile, "Timestamp every node and print a per-op time table");
  cmd->add_option("--device", device_selector, "Device index or name substring");
  cmd->add_option("--metrics", metrics, "Write the final figures here as JSON (what `vkpose sweep` ranks)")
      ->check(output_file());
  cmd->add_option("--checkpoint", config.checkpoint,
                  "Write a checkpoint here (every --checkpoint-every, and at the end)")
      ->check(output_file());
  cmd->add_option("--checkpoint-every", config.checkpoint_every, "Checkpoint every N steps")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--resume", config.resume, "Continue from this checkpoint up to --steps in total");
  add_distributed_options(*cmd);
  cmd->callback([] {
    options.resolve_model();
    auto device = Device::open({.selector = device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    print_data_parallel(config.batch);
    print_rmtrack_train_setup(config);
    if (!config.val_scenes.empty() && !config.val_split.empty() && config.val_split != config.split)
      fmt::print(
          "validation: scenes of split '{}', not of the training split: what is scored there is no test "
          "result\n",
          config.val_split);
    if (!config.resume.empty()) fmt::print("resuming from {}\n", config.resume);
    RmtrackTrainCallbacks callbacks;
    callbacks.progress = [](int step, float loss, double rate) {
      fmt::print("step {:>6}  loss {:.6f}  {:.2f} steps/s\n", step, loss, rate);
      std::fflush(stdout);
    };
    callbacks.validation = [](const RmtrackValidation& v) {
      fmt::print(
          "validation at step {}: {} frames, ADD(-S) < 0.1d {:.1f}% after one iteration ({:.1f}% at the "
          "perturbed start), mean ADD(-S) {:.2f} mm ({:.2f} mm), rotation {:.2f} deg ({:.2f}), translation {:.2f} mm "
          "({:.2f})\n",
          v.step, v.frames, 100 * v.accuracy_refined, 100 * v.accuracy_initial, 1e3 * v.mean_add_refined_m,
          1e3 * v.mean_add_initial_m, v.mean_rotation_refined_deg, v.mean_rotation_initial_deg,
          1e3 * v.mean_translation_refined_m, 1e3 * v.mean_translation_initial_m);
      for (const RmtrackValidation::SolverScore& f : v.flow_solvers)
        fmt::print(
            "  with the {} solver: ADD(-S) < 0.1d {:.1f}%, mean ADD(-S) {:.2f} mm, rotation {:.2f} deg, "
            "translation {:.2f} mm{}\n",
            rmtrack::pose_solver_name(f.solver), 100 * f.accuracy, 1e3 * f.mean_add_m, f.mean_rotation_deg,
            1e3 * f.mean_translation_m, f.unsolved ? fmt::format(" ({} unsolved)", f.unsolved) : "");
      std::fflush(stdout);
    };
    RmtrackTrainResult r = train_rmtrack(device, config, callbacks);
    fmt::print("samples: {} for training, {} held out for validation ({})\n", r.train_samples, r.val_samples,
               !config.val_scenes.empty() ? fmt::format("scenes {} of split {}", fmt::join(config.val_scenes, ","),
                                                        config.val_split.empty() ? config.split : config.val_split)
                                          : fmt::format("{:g}% of the training images in chunks of {}",
                                                        100 * config.val_carve.fraction, config.val_carve.chunk));
    fmt::print("recorded step: {} dispatches, {} barriers\n", r.nodes, r.barriers);
    std::string first_name = r.first_step ? fmt::format("step {}", r.first_step + 1) : "initial";
    const size_t tail = std::max<size_t>(1, r.losses.size() / 10);
    double tail_mean = 0;
    for (size_t i = r.losses.size() - tail; i < r.losses.size(); ++i) tail_mean += r.losses[i] / double(tail);
    fmt::print("loss: {} {:.6f}, final {:.6f}, mean of the last {} steps {:.6f} (predicting no change: {:.6f})\n",
               first_name, r.losses.front(), r.losses.back(), tail, tail_mean, r.zero_prediction_loss);
    if (!r.flow_losses.empty()) {
      double flow_tail = 0;
      for (size_t i = r.flow_losses.size() - tail; i < r.flow_losses.size(); ++i)
        flow_tail += r.flow_losses[i] / double(tail);
      fmt::print(
          "flow loss (before its weight): {} {:.6f}, mean of the last {} steps {:.6f} (predicting no flow: "
          "{:.6f})\n",
          first_name, r.flow_losses.front(), tail, flow_tail, r.zero_flow_loss);
    }
    if (!config.checkpoint.empty()) fmt::print("checkpoint: {} (step {})\n", config.checkpoint, config.steps);
    fmt::print("time per step: {:.1f} ms wall", r.wall_ms_per_step);
    if (config.profile)
      fmt::print(", {:.1f} ms on the device (timestamps)\n\n{}", r.device_ms_per_step, r.profile_table);
    fmt::print("\n");
    if (!metrics.empty() && World::get().root()) {
      std::map<std::string, double> m = {{"loss_tail_mean", tail_mean},
                                         {"zero_prediction_loss", r.zero_prediction_loss}};
      if (!r.validations.empty()) {
        m["val_add_accuracy"] = r.validations.back().accuracy_refined;
        m["val_add_accuracy_start"] = r.validations.back().accuracy_initial;
        m["val_mean_add_m"] = r.validations.back().mean_add_refined_m;
      }
      write_run_metrics(metrics, m);
    }
  });
}

}  // namespace vkp::cli
