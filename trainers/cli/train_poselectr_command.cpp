// `vkpose train poselectr`: PoseLecTr on a BOP-layout dataset, early stopping on a validation split
// carved out of the training images, the test split's ADD(-S) next to the mean pose and the box prior.
#include <CLI/CLI.hpp>
#include <chrono>
#include <memory>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/bop_pose/poselectr.h"
#include "trainers/cli/distributed_options.h"
#include "trainers/cli/option_checks.h"
#include "trainers/cli/validation_options.h"
#include "trainers/tools/sweep.h"

namespace vkp::cli {

void register_train_poselectr(CLI::App& train) {
  auto* cmd = train.add_subcommand("poselectr", "Train PoseLecTr on a BOP dataset (crops from scene_gt_info boxes)");
  static PoseLecTrTrainOptions o;
  static std::string variant = "legendre", device_selector, metrics;
  static bool paper_size = false, allocentric_rotation = false;
  static int epochs = 0, batch = 0, image_size = 0, width_divisor = 0;
  static double lr = 0, lr_decay = 0;
  cmd->add_option("--data", o.data, "BOP dataset root")->required();
  cmd->add_option("--variant", variant, "legendre | chebyshev (PoseLecTr+) | no-attention (*) | no-distillation (#)")
      ->capture_default_str();
  cmd->add_flag("--paper-size", paper_size, "224x224 crops, d 256, K 3, 3 sections, batch 32, lr 1e-4 (default: demo)");
  cmd->add_option("--epochs", epochs, "Epochs (default: the config's, 8)")->check(CLI::PositiveNumber);
  cmd->add_option("--steps-per-epoch", o.steps_per_epoch, "Steps per epoch (default: one pass)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--batch", batch, "Batch size (default: the config's)")->check(CLI::PositiveNumber);
  cmd->add_option("--image-size", image_size, "Square crop side, a multiple of 16 (default: the config's)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--backbone-width-divisor", width_divisor,
                  "ResNet50 with every width divided by this (default: the config's; 1 is the paper's)")
      ->check(CLI::IsMember({1, 2, 4, 8, 16}));
  cmd->add_option("--lr", lr, "Initial Adam learning rate (default: the config's)")->check(CLI::PositiveNumber);
  cmd->add_option("--lr-decay", lr_decay, "Learning-rate factor per epoch (default: the config's, 0.5 as the paper)")
      ->check(CLI::Range(1e-6, 1.0));
  cmd->add_option("--crop-jitter", o.crop_jitter,
                  "Training crops: box moved by up to this fraction of its side, side scaled by 1 +- it, afresh "
                  "each step (0: fixed boxes)")
      ->check(CLI::Range(0.0, 0.5))
      ->capture_default_str();
  cmd->add_flag("--allocentric", allocentric_rotation,
                "Rotation target relative to the crop's viewing ray (default: in the camera frame)");
  add_bop_split_options(*cmd, "crops", o.max_train_items, o.max_val_items, o.max_test_items, o.train_split,
                        o.test_split, o.validation);
  cmd->add_option("--seed", o.seed, "Seed for initialization and order")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--checkpoint", o.checkpoint, "Write the best validation epoch's parameters here (safetensors)")
      ->check(output_file());
  cmd->add_option("--out", o.out_dir,
                  "Write the test estimates (poselectr_results.csv), the baseline's (mean_pose_results.csv) and "
                  "report.json here, for `vkpose eval bop`")
      ->check(output_dir());
  cmd->add_option("--crop-scale", o.crop_scale, "Crop side / the larger side of the object's box")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--device", device_selector, "Device index or name substring");
  cmd->add_option("--metrics", metrics, "Write the final figures here as JSON (what `vkpose sweep` ranks)")
      ->check(output_file());
  add_distributed_options(*cmd);
  cmd->callback([] {
    auto parsed = parse_poselectr_variant(variant);
    if (!parsed)
      fail("train poselectr: --variant '{}' is not legendre, chebyshev, no-attention or no-distillation", variant);
    PoseLecTrConfig model = paper_size ? PoseLecTrConfig{} : PoseLecTrConfig::demo();
    model.apply(*parsed);
    if (epochs > 0) model.epochs = epochs;
    if (batch > 0) model.batch = batch;
    if (image_size > 0) model.image_height = model.image_width = image_size;
    if (width_divisor > 0) model.backbone_width_divisor = width_divisor;
    if (lr > 0) model.lr = lr;
    if (lr_decay > 0) model.lr_decay_per_epoch = lr_decay;
    o.model = model;
    o.allocentric = allocentric_rotation;
    auto device = Device::open({.selector = device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    print_data_parallel(model.batch);
    fmt::print(
        "poselectr ({}): {}x{} input, ResNet50{} to layer3, d {}, K {} ({}), {} sections{}{}, d_sk {}, batch {}, "
        "Adam lr {:g} x {:g} per epoch, {} epochs (early stopping, patience {})\n",
        poselectr_paper_name(*parsed), model.image_width, model.image_height,
        model.backbone_width_divisor > 1 ? fmt::format(" (widths / {})", model.backbone_width_divisor) : "",
        model.embed_dim, model.graph_order, graph_polynomial_name(model.polynomial), model.encoder_sections,
        model.spatial_attention ? ", sparsemax attention" : ", no attention",
        model.distillation_enabled ? ", distillation" : ", no distillation", model.bypass_dim, model.batch, model.lr,
        model.lr_decay_per_epoch, model.epochs, model.early_stopping_patience);
    fmt::print("targets: rotation {}, box translation code{}\n",
               o.allocentric ? "relative to the crop's viewing ray (allocentric)" : "in the camera frame",
               o.crop_jitter > 0 ? fmt::format("; training crops jittered by {:g}", o.crop_jitter) : "");
    PoseLecTrCallbacks cb = printing_callbacks();
    PoseLecTrTrainResult r = train_poselectr(device, o, cb);
    print_bop_pose_run(poselectr_paper_name(*parsed), r, o.test_split);
    if (!metrics.empty() && World::get().root()) write_run_metrics(metrics, bop_pose_metrics(r));
  });
}

}  // namespace vkp::cli
