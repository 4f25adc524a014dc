// `vkpose track`: runs a trained RMTrack checkpoint over one BOP scene as a sequence. The first frame starts from
// ground truth plus noise (as the paper does for LINEMOD); every frame renders at the previous estimate, crops,
// predicts and applies the relative pose, `--iterations` times. Writes the poses as a BOP results CSV and overlay
// PNGs (the rendered contour on the frame), and prints ADD(-S) / Proj2D next to holding the initial pose fixed.
#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "data/bop.h"
#include "models/rmtrack_geometry.h"
#include "render/image_io.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "trainers/checkpoint.h"
#include "trainers/rmtrack_data.h"
#include "trainers/rmtrack_pipeline.h"
#include "trainers/safetensors.h"

namespace vkp::cli {

namespace {

namespace fs = std::filesystem;

struct TrackOptions {
  std::string dataset, split = "test", weights, out, device;
  int scene = 0, obj_id = 0, iterations = 2;
  std::vector<double> init_noise = {5.0, 0.005, 0.01};  // rotation deg, xy m, z m
  uint64_t seed = 0;
  bool overlays = true;
};

std::array<double, 12> pose_mm(const rmtrack::Pose& p) {
  std::array<double, 9> R;
  std::array<double, 3> t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R[size_t(3 * r + c)] = p.R(r, c);
    t[size_t(r)] = p.t_m(r) * 1e3;
  }
  return make_pose(R, t);
}

void run_track(const TrackOptions& o) {
  if (o.iterations < 1) fail("track: --iterations must be at least 1");
  if (o.init_noise.size() != 3) fail("track: --init-noise takes rotation_deg,xy_m,z_m");
  // The model and crop scale the checkpoint was trained with.
  const SafeTensorsFile file = SafeTensorsFile::read(o.weights);
  auto config_it = file.metadata.find("config");
  if (config_it == file.metadata.end())
    fail("track: '{}' is not a vkpose checkpoint (no 'config' metadata)", o.weights);
  const nlohmann::json train_config = nlohmann::json::parse(config_it->second, nullptr, false);
  if (!train_config.is_object() || !train_config.contains("model") || !train_config.contains("crop_scale"))
    fail("track: checkpoint '{}' was not written by `vkpose train rmtrack` (config {})", o.weights, config_it->second);
  const RmtrackConfig model = rmtrack_config_from_json(train_config["model"].dump());

  RmtrackDataset data({.root = o.dataset, .split = o.split, .scenes = {o.scene}, .min_visib_fract = 0.0});
  const int obj_id = o.obj_id ? o.obj_id : data.samples().front().obj_id;
  std::vector<const RmtrackSample*> frames;
  for (const RmtrackSample& s : data.samples())
    if (s.obj_id == obj_id && (frames.empty() || frames.back()->im_id != s.im_id)) frames.push_back(&s);
  if (frames.empty()) fail("track: scene {} of '{}' has no frames of object {}", o.scene, o.dataset, obj_id);
  const RmtrackObject& object = data.object(obj_id);

  auto device = Device::open({.selector = o.device});
  fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
  auto store = std::make_shared<ParameterStore>(0);
  RmtrackPipelineOptions po;
  po.batch = 1;
  po.frame_width = data.width();
  po.frame_height = data.height();
  po.crop_scale = train_config["crop_scale"].get<double>();
  RmtrackPipeline pipeline(device, store, data.meshes(), model, po);
  load_checkpoint(o.weights, *store, nullptr);
  fmt::print("model: {}x{} crops, ViT depth {} width {}; checkpoint {}\n", model.input_size, model.input_size,
             model.vit.depth, model.vit.width, o.weights);
  fmt::print("scene {} object {}: {} frames, {} iteration(s) per frame\n", o.scene, obj_id, frames.size(),
             o.iterations);

  std::unique_ptr<Renderer> overlay_renderer;
  if (o.overlays) {
    overlay_renderer = std::make_unique<Renderer>(device);
    overlay_renderer->add_mesh(load_mesh(bop::model_path(o.dataset, obj_id)));
    fs::create_directories(fs::path(o.out) / "overlays");
  }
  fs::create_directories(o.out);

  Rng rng(o.seed, "track.init");
  const rmtrack::Perturbation noise{o.init_noise[0], o.init_noise[1], o.init_noise[2]};
  const rmtrack::Pose initial = rmtrack::perturb_pose(frames.front()->gt, noise, rng);
  rmtrack::Pose estimate = initial;
  std::vector<bop::PoseEstimate> results;
  auto error = [&](const rmtrack::Pose& gt, const rmtrack::Pose& est) {
    return object.symmetric ? object.points->adds_m(gt, est) : metrics::add_m(object.points->points(), gt, est);
  };
  size_t ok_tracked = 0, ok_fixed = 0, ok_proj_tracked = 0, ok_proj_fixed = 0;
  double add_tracked = 0, add_fixed = 0, network_s = 0;
  size_t rejected = 0;
  for (const RmtrackSample* s : frames) {
    RmtrackItem item;
    item.mesh = object.mesh;
    item.K = s->K;
    item.diameter_m = object.diameter_m;
    item.frame = data.frame(s->rgb_path);
    const auto begin = std::chrono::steady_clock::now();
    for (int k = 0; k < o.iterations; ++k) {
      item.source = estimate;
      pipeline.run({item});
      const rmtrack::Pose next = pipeline.refined({item})[0];
      item.frame = nullptr;  // uploaded once per frame
      // A prediction that puts the object behind the camera (or nearly at it) cannot be rendered: keep the previous.
      if (next.t_m.z() > 0.1 * estimate.t_m.z())
        estimate = next;
      else
        ++rejected;
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
    network_s += seconds;
    bop::PoseEstimate e;
    e.scene_id = o.scene;
    e.im_id = s->im_id;
    e.obj_id = obj_id;
    e.R = estimate.R;
    e.t_m = estimate.t_m;
    e.time_s = seconds;
    results.push_back(e);
    const double et = error(s->gt, estimate), ef = error(s->gt, initial);
    add_tracked += et;
    add_fixed += ef;
    ok_tracked += et < 0.1 * object.diameter_m;
    ok_fixed += ef < 0.1 * object.diameter_m;
    ok_proj_tracked += metrics::proj2d_px(object.points->points(), s->K, s->gt, estimate) < 5.0;
    ok_proj_fixed += metrics::proj2d_px(object.points->points(), s->K, s->gt, initial) < 5.0;
    if (overlay_renderer) {
      RenderItem r;
      r.pose = pose_mm(estimate);
      r.intrinsics = {s->K(0, 0), s->K(1, 1), s->K(0, 2), s->K(1, 2)};
      const RenderedImage im = overlay_renderer->render({r}, data.width(), data.height())[0];
      const RgbImage overlay = contour_overlay(read_rgb_image(s->rgb_path), im.mask, im.width, im.height);
      write_png((fs::path(o.out) / "overlays" / fmt::format("{:06d}.png", s->im_id)).string(), overlay);
    }
  }
  const std::string csv =
      (fs::path(o.out) / fmt::format("rmtrack_{}-{}.csv", fs::path(o.dataset).filename().string(), o.split)).string();
  bop::write_results_csv(csv, results);
  const double n = double(frames.size());
  fmt::print("{:<22} {:>16} {:>14} {:>16}\n", "", "ADD(-S) < 0.1d", "Proj2D < 5px", "mean ADD(-S) mm");
  fmt::print("{:<22} {:>15.1f}% {:>13.1f}% {:>16.2f}\n", "RMTrack", 100 * ok_tracked / n, 100 * ok_proj_tracked / n,
             1e3 * add_tracked / n);
  fmt::print("{:<22} {:>15.1f}% {:>13.1f}% {:>16.2f}\n", "initial pose held", 100 * ok_fixed / n,
             100 * ok_proj_fixed / n, 1e3 * add_fixed / n);
  fmt::print("tracking: {:.1f} frames/s ({:.1f} ms per refinement iteration: upload, render, crop, network)\n",
             n / network_s, 1e3 * network_s / (n * o.iterations));
  if (rejected) fmt::print("{} refinement(s) rejected: they put the object behind the camera\n", rejected);
  fmt::print("wrote {}{}\n", csv, o.overlays ? " and " + (fs::path(o.out) / "overlays").string() + "/*.png" : "");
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
  cmd->add_option("--iterations", o.iterations, "Refinement iterations per frame")->capture_default_str();
  cmd->add_option("--init-noise", o.init_noise, "First-frame noise: rotation_deg,xy_m,z_m (DeepIM-style sigmas)")
      ->delimiter(',')
      ->expected(3)
      ->capture_default_str();
  cmd->add_option("--seed", o.seed, "Seed of the initial noise")->capture_default_str();
  cmd->add_option("--out", o.out, "Output directory (results CSV, overlays/)")->required();
  cmd->add_flag("!--no-overlays", o.overlays, "Skip the overlay PNGs");
  cmd->add_option("--device", o.device, "Device index or name substring");
  cmd->callback([] { run_track(o); });
}

}  // namespace vkp::cli
