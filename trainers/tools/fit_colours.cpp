#include "trainers/tools/fit_colours.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "data/bop.h"
#include "layers/ops/crop_resize.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"
#include "layers/optimizers.h"
#include "render/render_compare.h"
#include "render/renderer.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/rmtrack/data.h"
#include "trainers/tracking/render_align.h"

namespace vkp {

namespace {

namespace fs = std::filesystem;

// The comparison both steps record: the model at the poses over the windows, against the frames' windows where
// the instance is visible. Returns the weighted squared difference's sum and the weights' sum.
struct Comparison {
  Tensor poses, intrinsics, crops, frames;  // inputs; frames [B, 4, H, W]: RGB and the visible mask
  Tensor squared_sum, weight_sum;
};

Comparison compare(Graph& g, const MeshLibrary& library, Tensor colours, int64_t B, int width, int height, int S) {
  Comparison c;
  c.poses = g.input("fit.poses", {B, 3, 4});
  c.intrinsics = g.input("fit.intrinsics", {B, 4});
  c.crops = g.input("fit.crops", {B, 4});
  c.frames = g.input("fit.frames", {B, 4, height, width});
  MeshTensors meshes = library.to_graph(g);
  meshes.colors = colours;
  RenderTensors r = render(meshes, g.constant_int("fit.mesh_ids", {B}, std::vector<int32_t>(size_t(B), 0)), c.poses,
                           c.intrinsics, c.crops, S, S);
  Tensor window = crop_resize(c.frames, c.crops, S, S);
  Tensor weight = expand(mul(r.coverage, slice(window, 1, 3, 4)), {B, 3, S, S});
  Tensor diff = sub(r.rgb, slice(window, 1, 0, 3));
  c.squared_sum = sum(mul(weight, mul(diff, diff)));
  c.weight_sum = sum(weight);
  return c;
}

}  // namespace

FitColoursResult fit_vertex_colours(std::shared_ptr<Device> device, RmtrackDataset& data, int obj_id,
                                    const FitColoursOptions& o) {
  if (o.frames < 2) fail("fit colours: --frames {} is below 2 (one to fit, one to check)", o.frames);
  if (o.iterations < 1 || o.batch < 1 || o.render_px < 8 || !(o.lr > 0) || !(o.window_scale > 0))
    fail("fit colours: iterations {}, batch {}, render size {}, lr {}, window scale {}: all must be positive (render "
         "size at least 8)",
         o.iterations, o.batch, o.render_px, o.lr, o.window_scale);
  const RmtrackObject& object = data.object(obj_id);
  Mesh mesh = data.meshes().mesh(object.mesh);
  if (!mesh.texture.empty())
    fail("fit colours: object {}'s model '{}' has a texture, which the vertex colours would not show", obj_id,
         mesh.name);
  std::vector<const RmtrackSample*> all;
  for (const RmtrackSample& s : data.samples())
    if (s.obj_id == obj_id) all.push_back(&s);
  if (all.size() < 2) fail("fit colours: object {} appears in {} frame(s); at least 2 are needed", obj_id, all.size());
  // Evenly spread over the dataset, alternating: even picks fit, odd ones check.
  const size_t picked = std::min(all.size(), size_t(o.frames));
  std::vector<const RmtrackSample*> fit, check;
  for (size_t i = 0; i < picked; ++i) (i % 2 ? check : fit).push_back(all[i * all.size() / picked]);

  const int W = data.width(), H = data.height(), S = o.render_px;
  const size_t hw = size_t(W) * size_t(H);
  const int64_t B = std::min<int64_t>(o.batch, int64_t(fit.size()));
  MeshLibrary library;
  library.add(mesh);
  const int64_t V = int64_t(library.vertex_count());
  std::vector<float> start = o.from_grey ? std::vector<float>(size_t(3 * V), 0.5f) : library.vertex_colors({0.5f, 0.5f, 0.5f});

  // Each sample's visible mask (1 where the instance shows; everywhere where the dataset has none), decoded once.
  std::map<const RmtrackSample*, std::vector<float>> visible;
  auto visible_mask = [&](const RmtrackSample* s) -> const std::vector<float>& {
    auto [at, fresh] = visible.try_emplace(s);
    if (!fresh) return at->second;
    if (!fs::exists(s->mask_visib_path)) return at->second = std::vector<float>(hw, 1.0f);
    const data::ImageU8 mask = bop::read_mask(s->mask_visib_path);
    if (mask.width != W || mask.height != H)
      fail("fit colours: mask '{}' is {}x{}, its frame {}x{}", s->mask_visib_path, mask.width, mask.height, W, H);
    at->second.resize(hw);
    for (size_t i = 0; i < hw; ++i) at->second[i] = mask.pixels[i * size_t(mask.channels)] > 127 ? 1.0f : 0.0f;
    return at->second;
  };

  // The inputs of a batch of samples.
  RenderAlignOptions window_options;
  window_options.window_scale = o.window_scale;
  auto upload = [&](CompiledStep& step, const Comparison& c, const std::vector<const RmtrackSample*>& batch) {
    std::vector<float> poses, k, crops, frames;
    frames.reserve(batch.size() * 4 * hw);
    for (const RmtrackSample* s : batch) {
      const rmtrack::Pose& pose = s->gt;
      for (double v : render_pose_mm(pose)) poses.push_back(float(v));
      k.insert(k.end(), {float(s->K(0, 0)), float(s->K(1, 1)), float(s->K(0, 2)), float(s->K(1, 2))});
      const rmtrack::ViewFieldWindow w = align_window(pose, s->K, object.diameter_m, window_options);
      crops.insert(crops.end(), {float(w.x0), float(w.y0), float(w.width), float(w.height)});
      const std::shared_ptr<const std::vector<float>> rgb = data.frame(s->rgb_path);
      frames.insert(frames.end(), rgb->begin(), rgb->end());
      const std::vector<float>& mask = visible_mask(s);
      frames.insert(frames.end(), mask.begin(), mask.end());
    }
    step.upload(c.poses, poses);
    step.upload(c.intrinsics, k);
    step.upload(c.crops, crops);
    step.upload(c.frames, frames);
  };

  // The fitting step: render, compare, backward, Adam.
  Graph g(device);
  Tensor colours = g.parameter("fit.colours", {V, 3}, Init::from(start));
  const Comparison fc = compare(g, library, colours, B, W, H, S);
  Tensor loss = mean_over_count(fc.squared_sum, fc.weight_sum);
  g.retain(loss);
  g.backward(loss);
  Optimizer adam(g, OptimizerConfig{.kind = OptimizerKind::Adam, .lr = o.lr});
  CompiledStep step = g.compile();

  // The check: the same comparison with the colours as an input, one frame at a time.
  Graph cg(device);
  Tensor check_colours = cg.input("fit.check_colours", {V, 3});
  const Comparison cc = compare(cg, library, check_colours, 1, W, H, S);
  cg.retain(cc.squared_sum);
  cg.retain(cc.weight_sum);
  CompiledStep check_step = cg.compile();
  FitColoursResult result;
  auto check_rms = [&](const std::vector<float>& values) {
    check_step.upload(check_colours, values);
    double squared = 0, weights = 0;
    for (const RmtrackSample* s : check) {
      upload(check_step, cc, {s});
      check_step.run();
      squared += check_step.read(cc.squared_sum)[0];
      weights += check_step.read(cc.weight_sum)[0];
    }
    result.check_pixels = size_t(weights / 3);
    return weights > 0 ? std::sqrt(squared / weights) : 0.0;
  };
  result.fit_frames = int(fit.size());
  result.check_frames = int(check.size());
  result.check_rms_before = check_rms(start);

  Rng rng(o.seed, "fit_colours.order");
  std::vector<size_t> order(fit.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  size_t next = order.size();
  for (int it = 0; it < o.iterations; ++it) {
    std::vector<const RmtrackSample*> batch;
    while (batch.size() < size_t(B)) {
      if (next == order.size()) {  // a new pass in a new order
        for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[rng.below(i)]);
        next = 0;
      }
      batch.push_back(fit[order[next++]]);
    }
    upload(step, fc, batch);
    step.run();
    result.losses.push_back(step.read(loss)[0]);
    if (o.progress_every > 0 && ((it + 1) % o.progress_every == 0 || it + 1 == o.iterations))
      fmt::print("fit colours: iteration {}/{}: loss {:.5f}\n", it + 1, o.iterations, result.losses.back());
  }
  std::vector<float> fitted = g.parameters().read_values(g.parameters().find("fit.colours"));
  for (float& v : fitted) v = std::clamp(v, 0.0f, 1.0f);
  result.check_rms_after = check_rms(fitted);
  result.mesh = std::move(mesh);
  result.mesh.colors = std::move(fitted);
  return result;
}

}  // namespace vkp
