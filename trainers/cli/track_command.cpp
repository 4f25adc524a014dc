// `vkpose track`: runs a trained RMTrack checkpoint over one BOP scene as a sequence (trainers/tracking/track.h).
// Writes the poses as a BOP results CSV and overlay PNGs (the rendered contour on the frame), and prints ADD(-S) /
// Proj2D next to holding the initial pose fixed.
#include <CLI/CLI.hpp>
#include <filesystem>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/option_checks.h"
#include "trainers/rmtrack/data.h"
#include "trainers/tracking/track.h"

namespace vkp::cli {

namespace {

namespace fs = std::filesystem;

struct TrackOptions {
  std::string dataset, split = "test", weights, out, device;
  int scene = 0, obj_id = 0, iterations = 2, align = 0, starts = 1, frame_step = 1;
  bool compare = false;
  std::vector<double> init_noise = {5.0, 0.005, 0.01};  // rotation deg, xy m, z m
  uint64_t seed = 0;
  bool overlays = true;
  RmtrackTrackOptions::Solver solver = RmtrackTrackOptions::Solver::Regression;
  RmtrackTrackOptions::AlignBy align_by = RmtrackTrackOptions::AlignBy::Flow;
  double align_depth_weight = 0;
};

// One way of refining, tracked from every start.
struct TrackRow {
  std::string name;
  int iterations = 0, align = 0;
  std::vector<RmtrackTrackResult> runs;
};

void run_track(const TrackOptions& o) {
  if (o.init_noise.size() != 3) fail("track: --init-noise takes rotation_deg,xy_m,z_m");
  if (o.iterations + o.align < 1) fail("track: --iterations 0 needs --align N (N > 0): nothing would refine the pose");
  if (o.compare && (o.iterations == 0 || o.align == 0))
    fail("track: --compare compares the network and the alignment; it needs both --iterations and --align above 0");
  const RmtrackCheckpointConfig trained = read_rmtrack_checkpoint_config(o.weights);
  RmtrackDataset data({.root = o.dataset, .split = o.split, .scenes = {o.scene}, .min_visib_fract = 0.0});
  auto device = Device::open({.selector = o.device});
  fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
  fmt::print("model: {}x{} crops, ViT depth {} width {}; checkpoint {}\n", trained.model.input_size,
             trained.model.input_size, trained.model.vit.depth, trained.model.vit.width, o.weights);
  fmt::print(
      "first frame: ground truth + noise of sigmas {} deg, {} mm across, {} mm along the line of sight; {} "
      "start(s), seeds {}-{}\n",
      o.init_noise[0], 1e3 * o.init_noise[1], 1e3 * o.init_noise[2], o.starts, o.seed, o.seed + o.starts - 1);
  const bool gradient = o.align_by == RmtrackTrackOptions::AlignBy::RenderGradient;
  if (o.align_depth_weight > 0 && !gradient)
    fail("track: --align-depth-weight is a term of --align-by render-gradient's loss, not of the flow alignment");
  std::vector<TrackRow> rows;
  const std::string network = o.solver == RmtrackTrackOptions::Solver::Regression
                                  ? "RMTrack"
                                  : fmt::format("RMTrack ({} solver)", rmtrack::pose_solver_name(o.solver));
  rows.push_back({o.iterations == 0 ? "alignment alone"
                  : o.align         ? network + " + alignment"
                                    : network,
                  o.iterations,
                  o.align,
                  {}});
  if (o.compare) {
    rows.push_back({network + " alone", o.iterations, 0, {}});
    rows.push_back({"alignment alone", 0, o.align, {}});
  }
  fs::create_directories(o.out);
  for (TrackRow& row : rows)
    for (int start = 0; start < o.starts; ++start) {
      RmtrackTrackOptions to;
      to.iterations = row.iterations;
      to.align_steps = row.align;
      to.init_noise = {o.init_noise[0], o.init_noise[1], o.init_noise[2]};
      to.seed = o.seed + uint64_t(start);
      to.solver = o.solver;
      to.frame_step = o.frame_step;
      to.align_by = o.align_by;
      to.gradient_align.depth_weight = o.align_depth_weight;
      const bool first = &row == &rows.front() && start == 0;  // the run whose poses and overlays are written
      if (first && o.overlays) to.overlays_dir = (fs::path(o.out) / "overlays").string();
      row.runs.push_back(track_rmtrack(device, o.weights, data, o.obj_id, to));
      if (o.starts > 1)
        fmt::print("{} from start {}: ADD(-S) < 0.1d on {:.1f}% of frames\n", row.name, start,
                   100 * row.runs.back().accuracy(0.1));
    }
  const RmtrackTrackResult& shown = rows.front().runs.front();
  fmt::print(
      "scene {} object {}: {} frames{}, {} network iteration(s) per frame (pose from the {}), then {} {} of "
      "alignment by {}\n",
      o.scene, shown.obj_id, shown.poses.size(), o.frame_step > 1 ? fmt::format(" (one in {})", o.frame_step) : "",
      o.iterations,
      o.solver == RmtrackTrackOptions::Solver::Regression ? "pose head"
      : o.solver == RmtrackTrackOptions::Solver::Flow     ? "flow head by PnP, depth from the pose head"
                                                          : "flow head by PnP",
      o.align, gradient ? "iteration(s)" : "step(s)",
      !gradient                    ? "optical flow"
      : o.align_depth_weight > 0 ? fmt::format("gradient through the renderer, with depth (weight {})", o.align_depth_weight)
                                   : "gradient through the renderer");
  const std::string csv =
      (fs::path(o.out) / fmt::format("rmtrack_{}-{}.csv", fs::path(o.dataset).filename().string(), o.split)).string();
  bop::write_results_csv(csv, shown.poses);

  // Each row's mean over the starts, and its worst start.
  auto table_row = [](const std::string& name, const std::vector<RmtrackTrackResult>& runs, bool fixed) {
    double add = 0, worst = 1, proj = 0, mean_mm = 0;
    for (const RmtrackTrackResult& r : runs) {
      add += r.accuracy(0.1, fixed) / double(runs.size());
      worst = std::min(worst, r.accuracy(0.1, fixed));
      proj += r.proj2d_accuracy(5.0, fixed) / double(runs.size());
      mean_mm += 1e3 * r.mean_error_m(fixed) / double(runs.size());
    }
    fmt::print("{:<34} {:>15.1f}% {:>11.1f}% {:>13.1f}% {:>16.2f}\n", name, 100 * add, 100 * worst, 100 * proj,
               mean_mm);
  };
  fmt::print("{:<34} {:>16} {:>12} {:>14} {:>16}\n", "", "ADD(-S) < 0.1d", "worst start", "Proj2D < 5px",
             "mean ADD(-S) mm");
  for (const TrackRow& row : rows) table_row(row.name, row.runs, false);
  table_row("initial pose held", rows.front().runs, true);
  const double frames = double(shown.poses.size());
  fmt::print(
      "tracking: {:.1f} frames/s ({:.1f} ms per frame: {} network iteration(s) of upload, render, crop and "
      "network; {} alignment step(s))\n",
      frames / shown.seconds, 1e3 * shown.seconds / frames, o.iterations, o.align);
  if (shown.unsolved)
    fmt::print("{} iteration(s) used the pose head: too few patches for PnP or no solution\n", shown.unsolved);
  if (shown.align_unsolved)
    fmt::print("{} frame(s) whose last alignment step found too few points or no fit\n", shown.align_unsolved);
  if (shown.rejected) fmt::print("{} refinement(s) rejected: they put the object behind the camera\n", shown.rejected);
  fmt::print("wrote {}{} (from start 0{})\n", csv,
             o.overlays ? " and " + fs::path(o.out).string() + "/overlays/*.png" : "",
             rows.size() > 1 ? fmt::format(", {}", rows.front().name) : "");
}

}  // namespace

void register_track(CLI::App& app) {
  auto* cmd = app.add_subcommand("track", "Track an object through a BOP scene with a trained RMTrack checkpoint");
  static TrackOptions o;
  cmd->add_option("--dataset", o.dataset, "BOP-layout dataset root")->required();
  cmd->add_option("--split", o.split, "Split")->capture_default_str();
  cmd->add_option("--scene", o.scene, "Scene id (its images, in im_id order, are the sequence)")
      ->required()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--obj-id", o.obj_id, "Object to track (default: the first annotated one)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--weights", o.weights, "Checkpoint of `vkpose train rmtrack`")->required();
  cmd->add_option("--iterations", o.iterations, "Network refinement iterations per frame (0: alignment only)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--align", o.align,
                  "Then this many steps per frame of render-and-compare alignment (not in the paper): by dense optical "
                  "flow (DIS, PnP on the rendered model points), or with --align-by render-gradient this many Adam "
                  "iterations through the differentiable renderer (tens, not a few)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  const std::map<std::string, RmtrackTrackOptions::AlignBy> align_names = {
      {"flow", RmtrackTrackOptions::AlignBy::Flow}, {"render-gradient", RmtrackTrackOptions::AlignBy::RenderGradient}};
  cmd->add_option("--align-by", o.align_by,
                  "flow (optical flow and PnP on the host) or render-gradient (a colour and silhouette loss against "
                  "the frame, minimized on the device through the renderer's gradient; for objects without texture)")
      ->transform(CLI::CheckedTransformer(align_names, CLI::ignore_case))
      ->capture_default_str();
  cmd->add_option("--align-depth-weight", o.align_depth_weight,
                  "With --align-by render-gradient: also compare the rendered depth with the frame's depth image "
                  "(BOP depth/), this weight times a robust depth term beside the colour loss (0.1 is a good start; "
                  "0: colour and silhouette only)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--init-noise", o.init_noise, "First-frame noise: rotation_deg,xy_m,z_m (DeepIM-style sigmas)")
      ->delimiter(',')
      ->expected(3)
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--frame-step", o.frame_step, "Track every this many frames (faster motion between them)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o.seed, "Seed of the initial noise (start k uses seed + k)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--starts", o.starts,
                  "Track from this many noisy first poses; the table gives the mean and the worst")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--compare", o.compare,
                "Also track with the network alone and with the alignment alone, from the same starts, as rows of "
                "the table (needs --iterations and --align above 0)");
  std::map<std::string, RmtrackTrackOptions::Solver> solver_names;
  for (auto solver : {rmtrack::PoseSolver::Regression, rmtrack::PoseSolver::Flow, rmtrack::PoseSolver::FlowPnp})
    solver_names[rmtrack::pose_solver_name(solver)] = solver;
  cmd->add_option("--solver", o.solver,
                  "regression (apply the pose head's relative pose, the paper's); flow (fit a pose to the flow head's "
                  "per-patch flow by PnP, keep its rotation and line of sight, the pose head's depth) or flow-pnp (all "
                  "of the fit); the flow solvers need a checkpoint trained with --flow-loss-weight")
      ->transform(CLI::CheckedTransformer(solver_names, CLI::ignore_case))
      ->capture_default_str();
  cmd->add_option("--out", o.out, "Output directory (results CSV, overlays/)")->required()->check(output_dir());
  cmd->add_flag("!--no-overlays", o.overlays, "Skip the overlay PNGs");
  cmd->add_option("--device", o.device, "Device index or name substring");
  cmd->callback([] { run_track(o); });
}

}  // namespace vkp::cli
