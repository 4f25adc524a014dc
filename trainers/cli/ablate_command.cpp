// `vkpose ablate poselectr`: the paper's ablation (the PoseLecTr paper's sec. 4.5) at the demo size: PoseLecTr,
// PoseLecTr+ (Chebyshev), PoseLecTr* (no spatial attention), PoseLecTr# (no distillation), each trained by the same
// schedule on the same crops, each epoch selected on the validation crops, then one table of validation and test
// ADD(-S) accuracies next to the test's mean-pose baseline and box prior.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <vector>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/bop_pose/poselectr.h"
#include "trainers/cli/validation_options.h"

namespace vkp::cli {

void register_ablate_stpose(CLI::App& ablate);  // trainers/cli/train_stpose_command.cpp

void register_ablate(CLI::App& app) {
  auto* ablate = app.add_subcommand("ablate", "Ablation studies");
  ablate->require_subcommand(1);
  register_ablate_stpose(*ablate);
  auto* cmd = ablate->add_subcommand("poselectr", "Train the four PoseLecTr variants at the demo size and compare");
  static PoseLecTrTrainOptions o;
  static std::string device_selector;
  static int epochs = 3, image_size = 0;
  cmd->add_option("--data", o.data, "BOP dataset root")->required();
  cmd->add_option("--epochs", epochs, "Epochs per variant")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--steps-per-epoch", o.steps_per_epoch, "Steps per epoch (default: one pass)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-train", o.max_train_items, "At most this many training crops (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-val", o.max_val_items, "At most this many validation crops (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--max-test", o.max_test_items, "At most this many test crops (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  add_bop_validation_options(*cmd, o.validation);
  cmd->add_option("--image-size", image_size, "Square crop side, a multiple of 16 (default: the demo's 64)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--lr", o.model.lr, "Initial Adam learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--crop-jitter", o.crop_jitter, "Training-crop jitter (train poselectr --crop-jitter)")
      ->check(CLI::Range(0.0, 0.5))
      ->capture_default_str();
  static bool allocentric_rotation = false;
  cmd->add_flag("--allocentric", allocentric_rotation,
                "Rotation target relative to the crop's viewing ray (see train)");
  cmd->add_option("--seed", o.seed, "Seed for initialization and order")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--device", device_selector, "Device index or name substring");
  cmd->callback([] {
    auto device = Device::open({.selector = device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    struct Row {
      PoseLecTrVariant variant;
      PoseLecTrTrainResult result;
    };
    std::vector<Row> rows;
    for (auto v : {PoseLecTrVariant::Legendre, PoseLecTrVariant::Chebyshev, PoseLecTrVariant::NoAttention,
                   PoseLecTrVariant::NoDistillation}) {
      PoseLecTrTrainOptions run = o;
      run.allocentric = allocentric_rotation;
      run.model = PoseLecTrConfig::demo();
      run.model.lr = o.model.lr;
      run.model.apply(v);
      if (image_size > 0) run.model.image_height = run.model.image_width = image_size;
      run.model.epochs = epochs;
      fmt::print("== {} ({})\n", poselectr_paper_name(v), poselectr_variant_name(v));
      std::fflush(stdout);
      PoseLecTrCallbacks cb;
      cb.epoch = [](const PoseLecTrEpochReport& r) {
        fmt::print("epoch {}: loss {:.4f}, validation ADD(-S) {:.1f}%, median errors {:.1f} deg / {:.1f} mm\n", r.epoch,
                   r.train_loss, 100 * r.add_accuracy, r.rotation_error_deg_median, 1e3 * r.translation_error_m_median);
        std::fflush(stdout);
      };
      rows.push_back({v, train_poselectr(device, run, cb)});
    }
    fmt::print(
        "\n| variant | validation ADD(-S) < 0.1 d | selected epoch | test ADD(-S) < 0.1 d | test median rot. err. "
        "(deg) | test median trans. err. (mm) | s/step |\n|---|---|---|---|---|---|---|\n");
    for (const Row& r : rows) {
      const PoseLecTrEpochReport& test = r.result.test.model;
      fmt::print("| {} | {:.1f}% | {} | {:.1f}% | {:.1f} | {:.1f} | {:.2f} |\n", poselectr_paper_name(r.variant),
                 100 * r.result.validation.model.add_accuracy, r.result.best_epoch, 100 * test.add_accuracy,
                 test.rotation_error_deg_median, 1e3 * test.translation_error_m_median, r.result.seconds_per_step);
    }
    const BopPoseSplitScores& first = rows.front().result.test;
    fmt::print("| test: mean pose (baseline) | | | {:.1f}% | | | |\n", 100 * first.mean_pose.add_accuracy);
    fmt::print(
        "| test: box prior (mean rotation and translation code in the crop's box) | | | {:.1f}% | {:.1f} | {:.1f} | "
        "|\n",
        100 * first.box_prior.add_accuracy, first.box_prior.rotation_error_deg_median,
        1e3 * first.box_prior.translation_error_m_median);
  });
}

}  // namespace vkp::cli
