#include "trainers/tracking/gradient_align.h"

#include <cmath>
#include <numbers>

#include "layers/ops/crop_resize.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/shape.h"
#include "layers/optimizers.h"
#include "layers/pose_geometry.h"
#include "render/render_compare.h"
#include "render/renderer.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/step.h"
#include "trainers/tracking/render_align.h"

namespace vkp {

struct GradientAligner::Step {
  std::unique_ptr<Graph> graph;
  std::unique_ptr<Optimizer> adam;
  std::unique_ptr<CompiledStep> step;
  Tensor r6_start, t_start, intrinsics, crop, frame, depth, loss, rotation_offset, translation_offset;
};

GradientAligner::GradientAligner(std::shared_ptr<Device> device, Mesh mesh_mm, double diameter_m, int frame_width,
                                 int frame_height, GradientAlignOptions options)
    : step_(std::make_unique<Step>()),
      diameter_m_(diameter_m),
      width_(frame_width),
      height_(frame_height),
      options_(options) {
  const GradientAlignOptions& o = options_;
  if (o.render_px < 8) fail("gradient alignment: render_px {} is below 8", o.render_px);
  if (o.iterations < 1) fail("gradient alignment: {} iterations; at least 1", o.iterations);
  if (!(diameter_m > 0)) fail("gradient alignment: the object's diameter {} m must be positive", diameter_m);
  if (o.depth_weight < 0 || !(o.depth_scale > 0))
    fail("gradient alignment: depth weight {} must be at least 0 and depth scale {} positive", o.depth_weight,
         o.depth_scale);
  if (frame_width < 1 || frame_height < 1) fail("gradient alignment: frame size {}x{}", frame_width, frame_height);
  Step& s = *step_;
  s.graph = std::make_unique<Graph>(device);
  Graph& g = *s.graph;
  const int S = o.render_px;
  MeshLibrary library;
  library.add(std::move(mesh_mm));
  MeshTensors meshes = library.to_graph(g);

  s.r6_start = g.input("align.r6_start", {1, 6});
  s.t_start = g.input("align.t_start", {1, 3});
  s.intrinsics = g.input("align.intrinsics", {1, 4});
  s.crop = g.input("align.crop", {1, 4});
  s.frame = g.input("align.frame", {1, 3, frame_height, frame_width});
  s.rotation_offset = g.parameter("align.rotation_offset", {1, 6}, Init::zeros());
  s.translation_offset = g.parameter("align.translation_offset", {1, 3}, Init::zeros());

  Tensor R = rotation_matrix_from_6d(add(s.r6_start, s.rotation_offset));                  // [1, 3, 3]
  Tensor t = reshape(add(s.t_start, s.translation_offset), {1, 3, 1});
  Tensor pose = concat({R, t}, 2);                                                          // [1, 3, 4]
  RenderSettings settings;
  settings.antialias = true;
  Tensor ids = g.constant_int("align.mesh_ids", {1}, {0});
  Tensor window = crop_resize(s.frame, s.crop, S, S);
  RenderTensors r = render(meshes, ids, pose, s.intrinsics, s.crop, S, S, settings);
  s.loss = render_compare_loss(r, window, o.blur_px);
  if (o.depth_weight > 0) {
    s.depth = g.input("align.depth", {1, 2, frame_height, frame_width});  // depth (mm), indicator
    Tensor depth_loss = render_depth_loss(r, crop_resize(s.depth, s.crop, S, S), o.depth_scale * 1e3 * diameter_m);
    s.loss = add(s.loss, scale(depth_loss, float(o.depth_weight)));
  }
  g.retain(s.loss);
  g.backward(s.loss);
  s.adam = std::make_unique<Optimizer>(
      g, OptimizerConfig{.kind = OptimizerKind::Adam,
                         .lr = o.rotation_lr,
                         .groups = {{.parameters = {"align.rotation_offset"}, .lr = o.rotation_lr},
                                    {.parameters = {"align.translation_offset"}, .lr = o.translation_lr}}});
  s.step = std::make_unique<CompiledStep>(g.compile());
}

GradientAligner::~GradientAligner() = default;

GradientAlignResult GradientAligner::align(const rmtrack::Pose& start, const Eigen::Matrix3d& K,
                                           const std::vector<float>& frame, const std::vector<float>& depth_mm) {
  const GradientAlignOptions& o = options_;
  Step& s = *step_;
  const size_t hw = size_t(width_) * size_t(height_);
  if (frame.size() != 3 * hw)
    fail("gradient alignment: the frame has {} values, {}x{} RGB needs {}", frame.size(), width_, height_, 3 * hw);
  if (o.depth_weight > 0 && depth_mm.size() != hw)
    fail("gradient alignment: a depth weight of {} needs the frame's depth, {}x{} values; got {}", o.depth_weight,
         width_, height_, depth_mm.size());
  RenderAlignOptions window_options;
  window_options.window_scale = o.window_scale;
  const rmtrack::ViewFieldWindow w = align_window(start, K, diameter_m_, window_options);

  // A fresh start: offsets and Adam's moments at zero, its step count too.
  ParameterStore& store = s.graph->parameters();
  for (const char* name : {"align.rotation_offset", "align.translation_offset"}) {
    int index = store.find(name);
    store.write_values(index, std::vector<float>(size_t(store.entry(index).numel), 0.0f));
    for (const std::string& state : store.state_names())
      store.write_state(state, index, std::vector<float>(size_t(store.entry(index).numel), 0.0f));
  }
  s.adam->set_steps(0);
  s.step->upload(s.r6_start, {float(start.R(0, 0)), float(start.R(1, 0)), float(start.R(2, 0)), float(start.R(0, 1)),
                              float(start.R(1, 1)), float(start.R(2, 1))});
  s.step->upload(s.t_start, {float(1e3 * start.t_m.x()), float(1e3 * start.t_m.y()), float(1e3 * start.t_m.z())});
  s.step->upload(s.intrinsics, {float(K(0, 0)), float(K(1, 1)), float(K(0, 2)), float(K(1, 2))});
  s.step->upload(s.crop, {float(w.x0), float(w.y0), float(w.width), float(w.height)});
  s.step->upload(s.frame, frame);
  if (o.depth_weight > 0) {
    std::vector<float> observed(2 * hw);
    for (size_t i = 0; i < hw; ++i) {
      const bool has = depth_mm[i] > 0 && std::isfinite(depth_mm[i]);
      observed[i] = has ? depth_mm[i] : 0.0f;
      observed[hw + i] = has ? 1.0f : 0.0f;
    }
    s.step->upload(s.depth, observed);
  }

  GradientAlignResult result;
  for (int i = 0; i < o.iterations; ++i) {
    double progress = o.iterations > 1 ? double(i) / double(o.iterations - 1) : 1.0;
    double factor = o.final_lr_fraction + (1 - o.final_lr_fraction) * 0.5 * (1 + std::cos(std::numbers::pi * progress));
    s.adam->set_group_lr(0, o.rotation_lr * factor);
    s.adam->set_group_lr(1, o.translation_lr * factor);
    s.step->run();
    result.losses.push_back(s.step->read(s.loss)[0]);
  }
  result.first_loss = result.losses.front();
  result.last_loss = result.losses.back();
  // The final pose: the start plus the offsets, through the same 6-D map (normalize, cross products).
  std::vector<float> dr = store.read_values(store.find("align.rotation_offset"));
  std::vector<float> dt = store.read_values(store.find("align.translation_offset"));
  Eigen::Vector3d a1(start.R(0, 0) + dr[0], start.R(1, 0) + dr[1], start.R(2, 0) + dr[2]);
  Eigen::Vector3d a2(start.R(0, 1) + dr[3], start.R(1, 1) + dr[4], start.R(2, 1) + dr[5]);
  Eigen::Vector3d x = a1.normalized(), z = x.cross(a2).normalized(), y = z.cross(x);
  result.pose.R.col(0) = x;
  result.pose.R.col(1) = y;
  result.pose.R.col(2) = z;
  result.pose.t_m = start.t_m + 1e-3 * Eigen::Vector3d(dt[0], dt[1], dt[2]);
  return result;
}

}  // namespace vkp
