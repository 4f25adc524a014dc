// `vkpose track`: runs a trained RMTrack checkpoint over one BOP scene as a sequence (trainers/rmtrack_track.h).
// Writes the poses as a BOP results CSV and overlay PNGs (the rendered contour on the frame), and prints ADD(-S) /
// Proj2D next to holding the initial pose fixed.
#include <CLI/CLI.hpp>
#include <filesystem>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/rmtrack_data.h"
#include "trainers/rmtrack_track.h"

namespace vkp::cli {

namespace {

namespace fs = std::filesystem;

struct TrackOptions {
  std::string dataset, split = "test", weights, out, device;
  int scene = 0, obj_id = 0, iterations = 2;
  std::vector<double> init_noise = {5.0, 0.005, 0.01};  // rotation deg, xy m, z m
  uint64_t seed = 0;
  bool overlays = true;
  RmtrackTrackOptions::Solver solver = RmtrackTrackOptions::Solver::Regression;
};

void run_track(const TrackOptions& o) {
  if (o.init_noise.size() != 3) fail("track: --init-noise takes rotation_deg,xy_m,z_m");
  const RmtrackCheckpointConfig trained = read_rmtrack_checkpoint_config(o.weights);
  RmtrackDataset data({.root = o.dataset, .split = o.split, .scenes = {o.scene}, .min_visib_fract = 0.0});
  auto device = Device::open({.selector = o.device});
  fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
  fmt::print("model: {}x{} crops, ViT depth {} width {}; checkpoint {}\n", trained.model.input_size,
             trained.model.input_size, trained.model.vit.depth, trained.model.vit.width, o.weights);
  RmtrackTrackOptions to;
  to.iterations = o.iterations;
  to.init_noise = {o.init_noise[0], o.init_noise[1], o.init_noise[2]};
  to.seed = o.seed;
  to.solver = o.solver;
  if (o.overlays) to.overlays_dir = (fs::path(o.out) / "overlays").string();
  fs::create_directories(o.out);
  const RmtrackTrackResult r = track_rmtrack(device, o.weights, data, o.obj_id, to);
  fmt::print("scene {} object {}: {} frames, {} iteration(s) per frame, pose from the {}\n", o.scene, r.obj_id,
             r.poses.size(), o.iterations,
             o.solver == RmtrackTrackOptions::Solver::Regression ? "pose head"
             : o.solver == RmtrackTrackOptions::Solver::Flow   ? "flow head by PnP (depth from the pose head)"
                                                               : "flow head by PnP");
  const std::string csv =
      (fs::path(o.out) / fmt::format("rmtrack_{}-{}.csv", fs::path(o.dataset).filename().string(), o.split)).string();
  bop::write_results_csv(csv, r.poses);
  fmt::print("{:<22} {:>16} {:>14} {:>16}\n", "", "ADD(-S) < 0.1d", "Proj2D < 5px", "mean ADD(-S) mm");
  for (bool fixed : {false, true})
    fmt::print("{:<22} {:>15.1f}% {:>13.1f}% {:>16.2f}\n", fixed ? "initial pose held" : "RMTrack",
               100 * r.accuracy(0.1, fixed), 100 * r.proj2d_accuracy(5.0, fixed), 1e3 * r.mean_error_m(fixed));
  const double frames = double(r.poses.size());
  fmt::print("tracking: {:.1f} frames/s ({:.1f} ms per refinement iteration: upload, render, crop, network)\n",
             frames / r.seconds, 1e3 * r.seconds / (frames * o.iterations));
  if (r.unsolved) fmt::print("{} iteration(s) used the pose head: too few patches for PnP or no solution\n", r.unsolved);
  if (r.rejected) fmt::print("{} refinement(s) rejected: they put the object behind the camera\n", r.rejected);
  fmt::print("wrote {}{}\n", csv, o.overlays ? " and " + to.overlays_dir + "/*.png" : "");
}

}  // namespace

void register_track(CLI::App& app) {
  auto* cmd = app.add_subcommand("track", "Track an object through a BOP scene with a trained RMTrack checkpoint");
  static TrackOptions o;
  cmd->add_option("--dataset", o.dataset, "BOP-layout dataset root")->required();
  cmd->add_option("--split", o.split, "Split")->capture_default_str();
  cmd->add_option("--scene", o.scene, "Scene id (its images, in im_id order, are the sequence)")->required();
  cmd->add_option("--obj-id", o.obj_id, "Object to track (default: the first annotated one)");
  cmd->add_option("--weights", o.weights, "Checkpoint of `vkpose train rmtrack`")->required();
  cmd->add_option("--iterations", o.iterations, "Refinement iterations per frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--init-noise", o.init_noise, "First-frame noise: rotation_deg,xy_m,z_m (DeepIM-style sigmas)")
      ->delimiter(',')
      ->expected(3)
      ->capture_default_str();
  cmd->add_option("--seed", o.seed, "Seed of the initial noise")->capture_default_str();
  std::map<std::string, RmtrackTrackOptions::Solver> solver_names;
  for (auto solver : {rmtrack::PoseSolver::Regression, rmtrack::PoseSolver::Flow, rmtrack::PoseSolver::FlowPnp})
    solver_names[rmtrack::pose_solver_name(solver)] = solver;
  cmd->add_option("--solver", o.solver,
                  "regression (apply the pose head's relative pose, the paper's); flow (fit a pose to the flow head's "
                  "per-patch flow by PnP, keep its rotation and line of sight, the pose head's depth) or flow-pnp (all "
                  "of the fit); the flow solvers need a checkpoint trained with --flow-loss-weight")
      ->transform(CLI::CheckedTransformer(solver_names, CLI::ignore_case))
      ->capture_default_str();
  cmd->add_option("--out", o.out, "Output directory (results CSV, overlays/)")->required();
  cmd->add_flag("!--no-overlays", o.overlays, "Skip the overlay PNGs");
  cmd->add_option("--device", o.device, "Device index or name substring");
  cmd->callback([] { run_track(o); });
}

}  // namespace vkp::cli
