// `vkpose fit-colours`: per-vertex colours of an object model fitted to a BOP dataset's frames at their
// ground-truth poses through the differentiable renderer (trainers/tools/fit_colours.h); writes the coloured PLY.
#include <CLI/CLI.hpp>

#include "render/mesh.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/option_checks.h"
#include "trainers/rmtrack/data.h"
#include "trainers/tools/fit_colours.h"

namespace vkp::cli {

namespace {

struct FitColoursCommand {
  std::string dataset, split = "train", out, device;
  std::vector<int> scenes;
  int obj_id = 0;
  double min_visib_fract = 0.3;
  FitColoursOptions fit;
};

void run_fit_colours(const FitColoursCommand& o) {
  RmtrackDataset data(
      {.root = o.dataset, .split = o.split, .scenes = o.scenes, .min_visib_fract = o.min_visib_fract});
  const int obj_id = o.obj_id > 0 ? o.obj_id : data.samples().front().obj_id;
  auto device = Device::open({.selector = o.device});
  fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
  const FitColoursResult r = fit_vertex_colours(device, data, obj_id, o.fit);
  save_ply(r.mesh, o.out);
  fmt::print(
      "object {}: fitted on {} frames, checked on {}: colour RMS difference on the check frames {:.4f} with the "
      "{} colours, {:.4f} with the fitted ones ({} pixels)\nwrote {} ({} vertices)\n",
      obj_id, r.fit_frames, r.check_frames, r.check_rms_before, o.fit.from_grey ? "grey" : "model's", r.check_rms_after,
      r.check_pixels, o.out, r.mesh.vertex_count());
}

}  // namespace

void register_fit_colours(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "fit-colours",
      "Fit an object model's per-vertex colours to a BOP dataset's frames at their ground-truth poses, through the "
      "differentiable renderer (for models without colours that a render-and-compare tracker must match)");
  static FitColoursCommand o;
  cmd->add_option("--dataset", o.dataset, "BOP-layout dataset root")->required();
  cmd->add_option("--split", o.split, "Split whose frames to fit to")->capture_default_str();
  cmd->add_option("--scenes", o.scenes, "Scene ids (default: all of the split)")->delimiter(',');
  cmd->add_option("--obj-id", o.obj_id, "Object whose model to colour (default: the first annotated one)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--min-visib-fract", o.min_visib_fract, "Skip instances less visible than this")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--frames", o.fit.frames,
                  "Use at most this many instances, spread over the split; alternate ones fit and check")
      ->capture_default_str()
      ->check(CLI::Range(2, 1 << 20));
  cmd->add_option("--iterations", o.fit.iterations, "Adam iterations")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--batch", o.fit.batch, "Frames per iteration")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--lr", o.fit.lr, "Adam's learning rate on the colours")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--render-px", o.fit.render_px, "Rendered window side in pixels")
      ->capture_default_str()
      ->check(CLI::Range(8, 1024));
  cmd->add_flag("--from-grey", o.fit.from_grey, "Start from grey rather than the model's own colours");
  cmd->add_option("--seed", o.fit.seed, "Seed of the order the frames are visited in")->capture_default_str();
  cmd->add_option("--out", o.out, "The coloured model (binary PLY, millimetres like the input)")
      ->required()
      ->check(output_file());
  cmd->add_option("--device", o.device, "Device index or name substring");
  cmd->callback([] { run_fit_colours(o); });
}

}  // namespace vkp::cli
