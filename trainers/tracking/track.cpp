#include "trainers/tracking/track.h"

#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "render/image_io.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/error.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "trainers/io/checkpoint.h"
#include "trainers/io/safetensors.h"
#include "trainers/rmtrack/data.h"
#include "trainers/rmtrack/pipeline.h"

namespace vkp {

namespace {

namespace fs = std::filesystem;

double fraction_below(const std::vector<double>& values, double limit) {
  if (values.empty()) return 0.0;
  size_t n = 0;
  for (double v : values) n += v < limit;
  return double(n) / double(values.size());
}

}  // namespace

RmtrackCheckpointConfig read_rmtrack_checkpoint_config(const std::string& path) {
  const SafeTensorsFile file = SafeTensorsFile::read(path);
  auto it = file.metadata.find("config");
  if (it == file.metadata.end()) fail("rmtrack: '{}' is not a vkpose checkpoint (no 'config' metadata)", path);
  const nlohmann::json config = nlohmann::json::parse(it->second, nullptr, false);
  if (!config.is_object() || !config.contains("model") || !config.contains("crop_scale") ||
      !config["crop_scale"].is_number())
    fail("rmtrack: checkpoint '{}' was not written by `vkpose train rmtrack` (config {})", path, it->second);
  return {rmtrack_config_from_json(config["model"].dump()), config["crop_scale"].get<double>()};
}

double RmtrackTrackResult::accuracy(double fraction, bool fixed) const {
  return fraction_below(fixed ? error_fixed_m : error_m, fraction * diameter_m);
}

double RmtrackTrackResult::proj2d_accuracy(double px, bool fixed) const {
  return fraction_below(fixed ? proj2d_fixed_px : proj2d_px, px);
}

double RmtrackTrackResult::mean_error_m(bool fixed) const {
  const std::vector<double>& v = fixed ? error_fixed_m : error_m;
  double sum = 0;
  for (double e : v) sum += e / double(v.size());
  return sum;
}

RmtrackTrackResult track_rmtrack(std::shared_ptr<Device> device, const std::string& weights, RmtrackDataset& data,
                                 int obj_id, const RmtrackTrackOptions& o) {
  if (o.iterations < 0 || o.align_steps < 0 || o.iterations + o.align_steps < 1)
    fail("track: {} refinement iteration(s) and {} alignment step(s) per frame; at least one of either is needed",
         o.iterations, o.align_steps);
  if (data.samples().empty()) fail("track: dataset '{}' has no annotated frames", data.root());
  const int scene = data.samples().front().scene_id;
  if (!obj_id) obj_id = data.samples().front().obj_id;
  std::vector<const RmtrackSample*> frames;
  for (const RmtrackSample& s : data.samples()) {
    if (s.scene_id != scene)
      fail("track: dataset '{}' holds scenes {} and {}; track one", data.root(), scene, s.scene_id);
    if (s.obj_id == obj_id && (frames.empty() || frames.back()->im_id != s.im_id)) frames.push_back(&s);
  }
  if (frames.empty()) fail("track: scene {} of '{}' has no frames of object {}", scene, data.root(), obj_id);
  if (o.frame_step < 1) fail("track: frame step {} (1 tracks every frame)", o.frame_step);
  if (o.frame_step > 1) {
    std::vector<const RmtrackSample*> every;
    for (size_t i = 0; i < frames.size(); i += size_t(o.frame_step)) every.push_back(frames[i]);
    frames = std::move(every);
  }
  const RmtrackObject& object = data.object(obj_id);

  const RmtrackCheckpointConfig trained = read_rmtrack_checkpoint_config(weights);
  auto store = std::make_shared<ParameterStore>(0);
  RmtrackPipelineOptions po;
  po.batch = 1;
  po.frame_width = data.width();
  po.frame_height = data.height();
  po.crop_scale = trained.crop_scale;
  if (o.solver != RmtrackTrackOptions::Solver::Regression && !trained.model.flow_head)
    fail("track: the flow solver needs a checkpoint trained with the flow loss; '{}' has no flow head", weights);
  std::unique_ptr<RmtrackPipeline> pipeline;  // the network; not built when only the alignment refines
  if (o.iterations > 0) {
    pipeline = std::make_unique<RmtrackPipeline>(device, store, data.meshes(), trained.model, po);
    load_checkpoint(weights, *store, nullptr);
  }

  std::unique_ptr<Renderer> overlay_renderer;
  if (!o.overlays_dir.empty()) {
    overlay_renderer = std::make_unique<Renderer>(device);
    overlay_renderer->add_mesh(load_mesh(bop::model_path(data.root(), obj_id)));
    fs::create_directories(o.overlays_dir);
  }

  std::unique_ptr<RenderAligner> aligner;
  std::unique_ptr<GradientAligner> gradient_aligner;
  if (o.align_steps > 0 && o.align_by == RmtrackTrackOptions::AlignBy::Flow)
    aligner = std::make_unique<RenderAligner>(device, data.meshes().mesh(object.mesh), object.diameter_m, o.align);
  if (o.align_steps > 0 && o.align_by == RmtrackTrackOptions::AlignBy::RenderGradient) {
    GradientAlignOptions go = o.gradient_align;
    go.iterations = o.align_steps;
    gradient_aligner = std::make_unique<GradientAligner>(device, data.meshes().mesh(object.mesh), object.diameter_m,
                                                         data.width(), data.height(), go);
  }

  Rng rng(o.seed, "track.init");
  const rmtrack::Pose initial = rmtrack::perturb_pose(frames.front()->gt, o.init_noise, rng);
  rmtrack::Pose estimate = initial;
  auto error = [&](const rmtrack::Pose& gt, const rmtrack::Pose& est) {
    return object.symmetric ? object.points->adds_m(gt, est) : metrics::add_m(object.points->points(), gt, est);
  };
  RmtrackTrackResult r;
  r.scene_id = scene;
  r.obj_id = obj_id;
  r.diameter_m = object.diameter_m;
  r.initial = initial;
  for (const RmtrackSample* s : frames) {
    RmtrackItem item;
    item.mesh = object.mesh;
    item.K = s->K;
    item.diameter_m = object.diameter_m;
    const std::shared_ptr<const std::vector<float>> frame = data.frame(s->rgb_path);
    item.frame = frame;
    const auto begin = std::chrono::steady_clock::now();
    for (int k = 0; k < o.iterations; ++k) {
      item.source = estimate;
      pipeline->run({item});
      rmtrack::Pose next = pipeline->refined({item})[0];
      if (o.solver != RmtrackTrackOptions::Solver::Regression) {
        const rmtrack::FlowPoseResult f = pipeline->flow_fits({item})[0];
        r.unsolved += !f.solved;  // the pose head's estimate stands
        next = rmtrack::solved_pose(o.solver, next, f);
      }
      item.frame = nullptr;  // uploaded once per frame
      // A prediction that puts the object behind the camera (or nearly at it) cannot be rendered: keep the previous.
      if (next.t_m.z() > 0.1 * estimate.t_m.z())
        estimate = next;
      else
        ++r.rejected;
    }
    if (aligner) {
      const RenderAlignStep a = aligner->align(estimate, s->K, *frame, data.width(), data.height(), o.align_steps);
      r.align_unsolved += !a.solved;
      estimate = a.pose;
    }
    if (gradient_aligner) {
      std::vector<float> depth_mm;
      if (o.gradient_align.depth_weight > 0) {
        if (!fs::exists(s->depth_path))
          fail("track: --align-depth-weight needs depth images; frame {} has none at '{}'", s->im_id, s->depth_path);
        const data::ImageF32 depth_m = bop::read_depth(s->depth_path, s->depth_scale);
        if (depth_m.width != data.width() || depth_m.height != data.height())
          fail("track: depth image '{}' is {}x{}, its frame {}x{}", s->depth_path, depth_m.width, depth_m.height,
               data.width(), data.height());
        depth_mm.resize(depth_m.pixels.size());
        for (size_t i = 0; i < depth_mm.size(); ++i) depth_mm[i] = 1e3f * depth_m.pixels[i];
      }
      estimate = gradient_aligner->align(estimate, s->K, *frame, depth_mm).pose;
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
    r.seconds += seconds;
    bop::PoseEstimate e;
    e.scene_id = scene;
    e.im_id = s->im_id;
    e.obj_id = obj_id;
    e.R = estimate.R;
    e.t_m = estimate.t_m;
    e.time_s = seconds;
    r.poses.push_back(e);
    r.error_m.push_back(error(s->gt, estimate));
    r.error_fixed_m.push_back(error(s->gt, initial));
    r.proj2d_px.push_back(metrics::proj2d_px(object.points->points(), s->K, s->gt, estimate));
    r.proj2d_fixed_px.push_back(metrics::proj2d_px(object.points->points(), s->K, s->gt, initial));
    if (overlay_renderer) {
      RenderItem ri;
      ri.pose = render_pose_mm(estimate);
      ri.intrinsics = {s->K(0, 0), s->K(1, 1), s->K(0, 2), s->K(1, 2)};
      const RenderedImage im = overlay_renderer->render({ri}, data.width(), data.height())[0];
      const RgbImage overlay = contour_overlay(read_rgb_image(s->rgb_path), im.mask, im.width, im.height);
      write_png((fs::path(o.overlays_dir) / fmt::format("{:06d}.png", s->im_id)).string(), overlay);
    }
  }
  return r;
}

}  // namespace vkp
