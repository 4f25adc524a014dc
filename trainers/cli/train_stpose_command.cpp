// `vkpose train stpose`: STPose on a BOP-layout dataset, the epoch selected on a validation split carved
// out of the training images, the test split's ADD(-S) next to the mean pose and the box prior; and
// `vkpose ablate stpose`: the paper's table 2 variants (a) none, (b) +DCN, (c) +TAS, (d) +ECN at the demo size.
#include <CLI/CLI.hpp>
#include <memory>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/bop_pose/stpose.h"
#include "trainers/cli/distributed_options.h"
#include "trainers/cli/option_checks.h"
#include "trainers/cli/validation_options.h"
#include "trainers/tools/sweep.h"

namespace vkp::cli {

namespace {

// The options both commands share; `model` is filled from the flags by apply().
struct STPoseFlags {
  STPoseTrainOptions o;
  std::string device_selector, boxes = "gt", translation;
  bool paper_size = false;
  int epochs = 0, batch = 0, image_size = 0, encoder_layers = 0, decoder_layers = 0, width_divisor = 0;
  double lr = 0, keep_ratio = 0;

  void add(CLI::App* cmd) {
    cmd->add_option("--data", o.data, "BOP dataset root")->required();
    cmd->add_flag("--paper-size", paper_size,
                  "PoET/STPose size: 640x480, hidden 256, FFN 1024, 8 heads, 6 + 6 layers (default: the demo size)");
    cmd->add_option("--epochs", epochs, "Epochs (default: the config's)")->check(CLI::PositiveNumber);
    cmd->add_option("--steps-per-epoch", o.steps_per_epoch, "Steps per epoch (default: one pass)")
        ->check(CLI::NonNegativeNumber);
    cmd->add_option("--batch", batch, "Images per step (default: the config's)")->check(CLI::PositiveNumber);
    cmd->add_option("--image-size", image_size, "Square input side, a multiple of 32 (default: the config's)")
        ->check(CLI::PositiveNumber);
    cmd->add_option("--encoder-layers", encoder_layers, "Encoder layers (default: the config's)")
        ->check(CLI::PositiveNumber);
    cmd->add_option("--decoder-layers", decoder_layers, "Decoder layers (default: the config's)")
        ->check(CLI::PositiveNumber);
    cmd->add_option("--backbone-width-divisor", width_divisor,
                    "ResNet50 with every width divided by this (default: the config's; 1 is PoET's)")
        ->check(CLI::IsMember({1, 2, 4, 8, 16}));
    cmd->add_option("--lr", lr, "AdamW learning rate (default: 2e-4)")->check(CLI::PositiveNumber);
    cmd->add_option("--keep-ratio", keep_ratio, "TAS: the share k of tokens each encoder layer updates (default 0.1)")
        ->check(CLI::Range(1e-6, 1.0));
    cmd->add_option("--translation", translation,
                    "Translation target: metres (PoET's) or box (the code relative to the query box, as PoseLecTr's "
                    "crops; default: the config's)")
        ->check(CLI::IsMember({"metres", "box"}));
    cmd->add_option("--boxes", boxes, "Query boxes: gt | jitter (training; gt at evaluation) | detector")
        ->capture_default_str();
    cmd->add_option("--jitter", o.jitter, "Box jitter, a fraction of the box size")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 0.9));
    cmd->add_option("--detector-boxes", o.detector_boxes,
                    "CSV scene_id,im_id,obj_id,x,y,w,h[,score] for --boxes detector");
    add_bop_split_options(*cmd, "images", o.max_train_images, o.max_val_images, o.max_test_images, o.train_split,
                          o.test_split, o.validation);
    cmd->add_option("--seed", o.seed, "Seed for initialization and order")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    cmd->add_option("--device", device_selector, "Device index or name substring");
  }

  STPoseConfig apply() {
    STPoseConfig m = paper_size ? STPoseConfig{} : STPoseConfig::demo();
    if (epochs > 0) m.epochs = epochs;
    if (batch > 0) m.batch = batch;
    if (image_size > 0) m.image_height = m.image_width = image_size;
    if (encoder_layers > 0) m.encoder_layers = encoder_layers;
    if (decoder_layers > 0) m.decoder_layers = decoder_layers;
    if (lr > 0) m.lr = lr;
    if (width_divisor > 0) m.backbone_width_divisor = width_divisor;
    if (keep_ratio > 0) m.keep_ratio = keep_ratio;
    if (!translation.empty())
      m.translation = translation == "box" ? STPoseTranslation::BoxCode : STPoseTranslation::Metres;
    if (boxes == "gt")
      o.boxes = STPoseBoxSource::GroundTruth;
    else if (boxes == "jitter")
      o.boxes = STPoseBoxSource::Jittered;
    else if (boxes == "detector")
      o.boxes = STPoseBoxSource::Detector;
    else
      fail("stpose: --boxes '{}' is not gt, jitter or detector", boxes);
    return m;
  }
};

std::string describe(const STPoseConfig& m) {
  return fmt::format(
      "{}x{} input, ResNet50{}, hidden {}, FFN {}, {} heads, {} levels, {} points, {} + {} layers, DCN {}, TAS {} (k "
      "{:g}), ECN "
      "{}, {} heads, translation target {}, batch {}, AdamW lr {:g} wd {:g}, clip {:g}, {} epochs",
      m.image_width, m.image_height,
      m.backbone_width_divisor > 1 ? fmt::format(" (widths / {})", m.backbone_width_divisor) : "", m.hidden, m.ffn,
      m.heads, m.levels, m.points, m.encoder_layers, m.decoder_layers, m.dcn ? "on" : "off", m.tas ? "on" : "off",
      m.keep_ratio, m.ecn ? "on" : "off", m.class_specific ? "class-specific" : "class-agnostic",
      stpose_translation_name(m.translation), m.batch, m.lr, m.weight_decay, m.clip_grad_norm, m.epochs);
}

}  // namespace

void register_train_stpose(CLI::App& train) {
  auto* cmd = train.add_subcommand("stpose", "Train STPose on a BOP dataset (full images, one query per box)");
  static STPoseFlags f;
  static std::string metrics;
  static bool no_dcn = false, no_tas = false, no_ecn = false, agnostic = false;
  f.add(cmd);
  cmd->add_flag("--no-dcn", no_dcn, "Fixed sampling offsets (table 2's DCN off)");
  cmd->add_flag("--no-tas", no_tas, "Every encoder layer updates every token");
  cmd->add_flag("--no-ecn", no_ecn, "Plain encoder chaining");
  cmd->add_flag("--class-agnostic", agnostic, "One translation and rotation head for all objects");
  cmd->add_option("--out", f.o.out_dir,
                  "Write stpose_results.csv, mean_pose_results.csv and report.json here, for `vkpose eval bop`")
      ->check(output_dir());
  cmd->add_option("--metrics", metrics, "Write the final figures here as JSON (what `vkpose sweep` ranks)")
      ->check(output_file());
  add_distributed_options(*cmd);
  cmd->callback([] {
    STPoseConfig m = f.apply();
    m.dcn = !no_dcn, m.tas = !no_tas, m.ecn = !no_ecn, m.class_specific = !agnostic;
    f.o.model = m;
    auto device = Device::open({.selector = f.device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    print_data_parallel(m.batch);
    fmt::print("stpose: {}; boxes {}\n", describe(m), stpose_box_source_name(f.o.boxes));
    STPoseTrainResult r = train_stpose(device, f.o, printing_callbacks());
    print_bop_pose_run("STPose", r, f.o.test_split);
    if (!metrics.empty() && World::get().root()) write_run_metrics(metrics, bop_pose_metrics(r));
  });
}

void register_ablate_stpose(CLI::App& ablate) {
  auto* cmd =
      ablate.add_subcommand("stpose", "Train the paper's table 2 variants (a)-(d) at the demo size and compare");
  static STPoseFlags f;
  f.epochs = 4;
  f.add(cmd);
  cmd->callback([] {
    auto device = Device::open({.selector = f.device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    struct Variant {
      const char* name;
      bool dcn, tas, ecn;
      STPoseTrainResult result;
    };
    std::vector<Variant> rows = {{"(a)", false, false, false, {}},
                                 {"(b) +DCN", true, false, false, {}},
                                 {"(c) +DCN +TAS", true, true, false, {}},
                                 {"(d) +DCN +TAS +ECN (STPose)", true, true, true, {}}};
    for (Variant& v : rows) {
      STPoseTrainOptions run = f.o;
      run.model = f.apply();
      run.model.dcn = v.dcn, run.model.tas = v.tas, run.model.ecn = v.ecn;
      fmt::print("== {}: {}\n", v.name, describe(run.model));
      std::fflush(stdout);
      BopPoseCallbacks cb = printing_callbacks();
      cb.progress = nullptr;
      v.result = train_stpose(device, run, cb);
    }
    fmt::print("\n| | (a) | (b) | (c) | (d) |\n|---|---|---|---|---|\n");
    fmt::print("| DCN | {} | {} | {} | {} |\n", "no", "yes", "yes", "yes");
    fmt::print("| TAS | {} | {} | {} | {} |\n", "no", "no", "yes", "yes");
    fmt::print("| ECN | {} | {} | {} | {} |\n", "no", "no", "no", "yes");
    auto row = [&](const char* label, auto value) {
      fmt::print("| {} |", label);
      for (const Variant& v : rows) fmt::print(" {} |", value(v.result));
      fmt::print("\n");
    };
    row("validation ADD(-S) < 0.1 d",
        [](const STPoseTrainResult& r) { return fmt::format("{:.1f}%", 100 * r.validation.model.add_accuracy); });
    row("validation median ADD(-S) (d)",
        [](const STPoseTrainResult& r) { return fmt::format("{:.3f}", r.validation.model.add_error_median_d); });
    row("selected epoch", [](const STPoseTrainResult& r) { return fmt::format("{}", r.best_epoch); });
    row("test ADD(-S) < 0.1 d",
        [](const STPoseTrainResult& r) { return fmt::format("{:.1f}%", 100 * r.test.model.add_accuracy); });
    row("s / step", [](const STPoseTrainResult& r) { return fmt::format("{:.2f}", r.seconds_per_step); });
    fmt::print("| test: mean pose (baseline) | {:.1f}% | | | |\n",
               100 * rows.front().result.test.mean_pose.add_accuracy);
    fmt::print("| test: box prior (mean rotation, box translation code) | {:.1f}% | | | |\n",
               100 * rows.front().result.test.box_prior.add_accuracy);
  });
}

}  // namespace vkp::cli
