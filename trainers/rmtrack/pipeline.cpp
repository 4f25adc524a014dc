#include "trainers/rmtrack/pipeline.h"

#include <algorithm>
#include <cstring>

#include "layers/ops/crop_resize.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/loss.h"
#include "layers/ops/shape.h"
#include "render/render_compare.h"
#include "runtime/error.h"
#include "runtime/graph.h"

namespace vkp {

namespace {

// The label as the network outputs it: the translation part times translation_output_scale.
rmtrack::Label network_label(const RmtrackItem& item, double translation_output_scale) {
  rmtrack::Label label = rmtrack::relative_pose_label(item.source, *item.target);
  for (size_t k = 3; k < 6; ++k) label[k] *= translation_output_scale;
  return label;
}

}  // namespace

RmtrackPipeline::RmtrackPipeline(std::shared_ptr<Device> device, std::shared_ptr<ParameterStore> store,
                                 const MeshLibrary& meshes, const RmtrackConfig& model, const RmtrackPipelineOptions& o)
    : options_(o), model_config_(model) {
  if (o.batch < 1 || o.frame_width < 1 || o.frame_height < 1)
    fail("rmtrack: batch {} and frame size {}x{} must be positive", o.batch, o.frame_width, o.frame_height);
  graph_ = std::make_unique<Graph>(std::move(device), Graph::Mode::Capture, std::move(store));
  Graph& g = *graph_;
  g.training = o.training;
  const int64_t B = o.batch, S = model.input_size;
  MeshTensors mesh_tensors = meshes.to_graph(g);
  frames_ = g.input("rmtrack.frames", {B, 3, o.frame_height, o.frame_width});
  mesh_ids_ = g.input("rmtrack.mesh_ids", {B}, DType::I32);
  poses_ = g.input("rmtrack.source_poses_mm", {B, 3, 4});
  intrinsics_ = g.input("rmtrack.intrinsics", {B, 4});
  crops_ = g.input("rmtrack.crop_windows", {B, 4});
  // The rendering at the source pose, drawn directly as the crop (K adjusted), and the frame at the same window.
  const RenderTensors source = render(mesh_tensors, mesh_ids_, poses_, intrinsics_, crops_, int(S), int(S));
  rendered_ = source.rgb;
  frame_crop_ = crop_resize(frames_, crops_, S, S);
  if (o.synthetic_frames) {
    if (!o.training) fail("rmtrack: synthetic frames are for training steps only");
    // select 1: mask * clamp(light * rgb(target)) + (1 - mask) * background crop; select 0: the real crop.
    target_poses_ = g.input("rmtrack.synthetic_target_poses_mm", {B, 3, 4});
    background_windows_ = g.input("rmtrack.synthetic_background_windows", {B, 4});
    light_ = g.input("rmtrack.synthetic_light", {B, 3, 1, 1});
    synthetic_select_ = g.input("rmtrack.synthetic_select", {B, 1, 1, 1});
    const RenderTensors target = render(mesh_tensors, mesh_ids_, target_poses_, intrinsics_, crops_, int(S), int(S));
    const Tensor lit = mul(target.rgb, light_);
    const Tensor clamped = scale(relu(scale(relu(lit), -1.0f, 1.0f)), -1.0f, 1.0f);  // 1 - relu(1 - relu(x))
    const Tensor background = crop_resize(frames_, background_windows_, S, S);
    const Tensor synthetic = add(background, mul(target.mask, sub(clamped, background)));
    frame_crop_ = add(frame_crop_, mul(synthetic_select_, sub(synthetic, frame_crop_)));
  }
  model_ = std::make_unique<Rmtrack>(g, model);
  const Rmtrack::Outputs outputs = model_->forward(concat({frame_crop_, rendered_}, 1));
  prediction_ = outputs.pose;
  if (outputs.flow.valid() && !o.training) {  // the tracker's flow solver reads them
    predicted_flow_ = outputs.flow;
    rendered_xyz_ = source.xyz;
    rendered_mask_ = source.mask;
    for (Tensor t : {predicted_flow_, rendered_xyz_, rendered_mask_}) g.retain(t);
  }
  g.retain(prediction_);
  g.retain(rendered_);  // readable after a run: overlays, debugging, tests
  g.retain(frame_crop_);
  if (o.training) {
    Tensor label_loss, pm_loss;
    if (o.loss != RmtrackLoss::PointMatching) {
      labels_ = g.input("rmtrack.labels", {B, 6});
      label_loss = mse_loss(prediction_, labels_);
    }
    if (o.loss != RmtrackLoss::Label) {
      if (o.loss_points < 1) fail("rmtrack: the point-matching loss needs at least one point, not {}", o.loss_points);
      const int64_t P = o.loss_points;
      point_matching_ = {g.input("rmtrack.pm_source_points", {B, P, 3}), g.input("rmtrack.pm_source_translation", {B, 1, 3}),
                         g.input("rmtrack.pm_source_depth", {B, 1, 1}), g.input("rmtrack.pm_target_points", {B, P, 3})};
      pm_loss = point_matching_loss(prediction_, point_matching_, model.translation_output_scale);
      for (int m = 0; m < meshes.size(); ++m) model_points_m_.push_back(sample_model_points(meshes.mesh(m), P));
    }
    loss_ = !label_loss.valid() ? pm_loss : !pm_loss.valid() ? label_loss : add(label_loss, pm_loss);
    if (o.flow_loss_weight != 0) {
      if (!outputs.flow.valid()) fail("rmtrack: --flow-loss-weight needs a model with the flow head (flow_head)");
      if (!(o.flow_loss_weight > 0)) fail("rmtrack: flow loss weight {} must be positive", o.flow_loss_weight);
      flow_inputs_ = {g.input("rmtrack.flow_rotation", {B, 3, 3}), g.input("rmtrack.flow_translation_mm", {B, 3, 1}),
                      g.input("rmtrack.flow_focal", {B, 2, 1}), g.input("rmtrack.flow_centre", {B, 2, 1})};
      const FlowTarget target = flow_target(flow_inputs_, source.xyz, source.mask);
      flow_loss_ = vkp::flow_loss(outputs.flow, target);
      zero_flow_loss_ = vkp::flow_loss(scale(target.flow, 0.0f), target);
      g.retain(flow_loss_);
      g.retain(zero_flow_loss_);
    }
    if (o.render_loss_weight != 0) {
      if (!(o.render_loss_weight > 0)) fail("rmtrack: render loss weight {} must be positive", o.render_loss_weight);
      RenderSettings antialiased;
      antialiased.antialias = true;
      const Tensor pose = predicted_pose_mm(prediction_, poses_, model.translation_output_scale);
      const RenderTensors predicted = render(mesh_tensors, mesh_ids_, pose, intrinsics_, crops_, int(S), int(S), antialiased);
      render_loss_ = render_compare_loss(predicted, frame_crop_, 1.0);
      g.retain(render_loss_);
    }
    g.retain(loss_);  // run() returns the pose loss; the flow and render losses are read on their own
    Tensor total = flow_loss_.valid() ? add(loss_, scale(flow_loss_, float(o.flow_loss_weight))) : loss_;
    if (render_loss_.valid()) total = add(total, scale(render_loss_, float(o.render_loss_weight)));
    g.backward(total);
    optimizer_ = std::make_unique<Optimizer>(g, o.optimizer);
  }
  step_ = std::make_unique<CompiledStep>(g.compile(o.profile));
  frame_data_.assign(size_t(B) * 3 * size_t(o.frame_height) * size_t(o.frame_width), 0.0f);
  step_->upload(frames_, frame_data_);
}

RmtrackPipeline::~RmtrackPipeline() = default;

float RmtrackPipeline::run(const std::vector<RmtrackItem>& items) {
  const size_t B = size_t(options_.batch);
  if (items.size() != B) fail("rmtrack: a batch of {} items for a step built for {}", items.size(), B);
  const size_t frame_floats = 3 * size_t(options_.frame_height) * size_t(options_.frame_width);
  std::vector<int32_t> ids(B);
  std::vector<float> poses(B * 12), intrinsics(B * 4), crops(B * 4), labels(B * 6);
  const size_t P = model_points_m_.empty() ? 0 : size_t(options_.loss_points);
  std::vector<float> pm_source(B * P * 3), pm_translation(B * 3), pm_depth(B), pm_target(B * P * 3);
  std::vector<float> target_poses(B * 12), background_windows(B * 4), light(B * 3, 1.0f), select(B, 0.0f);
  std::vector<float> flow_rotation(B * 9), flow_translation(B * 3), flow_focal(B * 2), flow_centre(B * 2);
  bool frames_changed = false;
  for (size_t b = 0; b < B; ++b) {
    const RmtrackItem& it = items[b];
    ids[b] = it.mesh;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) poses[b * 12 + size_t(r) * 4 + size_t(c)] = float(it.source.R(r, c));
      poses[b * 12 + size_t(r) * 4 + 3] = float(it.source.t_m(r) * 1e3);  // the renderer works in mm
    }
    intrinsics[b * 4 + 0] = float(it.K(0, 0));
    intrinsics[b * 4 + 1] = float(it.K(1, 1));
    intrinsics[b * 4 + 2] = float(it.K(0, 2));
    intrinsics[b * 4 + 3] = float(it.K(1, 2));
    const rmtrack::ViewFieldWindow w = window(it);
    crops[b * 4 + 0] = float(w.x0);
    crops[b * 4 + 1] = float(w.y0);
    crops[b * 4 + 2] = float(w.width);
    crops[b * 4 + 3] = float(w.height);
    if (it.synthetic && !options_.synthetic_frames)
      fail("rmtrack: item {} has a synthetic frame; the step was built without synthetic_frames", b);
    if (options_.synthetic_frames) {
      const rmtrack::Pose& pose = it.synthetic ? it.target.value() : it.source;  // unused when not synthetic
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) target_poses[b * 12 + size_t(r) * 4 + size_t(c)] = float(pose.R(r, c));
        target_poses[b * 12 + size_t(r) * 4 + 3] = float(pose.t_m(r) * 1e3);
      }
      const RmtrackSyntheticFrame f = it.synthetic.value_or(RmtrackSyntheticFrame{{w.x0, w.y0, w.width, w.height}});
      for (size_t k = 0; k < 4; ++k) background_windows[b * 4 + k] = float(f.background_window[k]);
      if (!(f.background_window[2] > 0 && f.background_window[3] > 0))
        fail("rmtrack: item {} has a background window of {} x {} pixels", b, f.background_window[2], f.background_window[3]);
      for (size_t c = 0; c < 3; ++c) light[b * 3 + c] = float(f.light[c]);
      select[b] = it.synthetic ? 1.0f : 0.0f;
    }
    if (it.frame) {
      if (it.frame->size() != frame_floats)
        fail("rmtrack: item {} has a frame of {} values, the step takes [3, {}, {}]", b, it.frame->size(),
             options_.frame_height, options_.frame_width);
      std::copy(it.frame->begin(), it.frame->end(), frame_data_.begin() + std::ptrdiff_t(b * frame_floats));
      frames_changed = true;
    }
    if (options_.training) {
      if (!it.target) fail("rmtrack: training item {} has no target pose", b);
      const rmtrack::Label label = network_label(it, model_config_.translation_output_scale);
      for (size_t k = 0; k < 6; ++k) labels[b * 6 + k] = float(label[k]);
      if (flow_loss_.valid()) {
        const std::array<double, 4> k = rmtrack::crop_intrinsics(it.K, w, int(model_config_.input_size));
        for (int r = 0; r < 3; ++r) {
          for (int c = 0; c < 3; ++c) flow_rotation[b * 9 + size_t(r) * 3 + size_t(c)] = float(it.target->R(r, c));
          flow_translation[b * 3 + size_t(r)] = float(it.target->t_m(r) * 1e3);
        }
        for (size_t a = 0; a < 2; ++a) flow_focal[b * 2 + a] = float(k[a]), flow_centre[b * 2 + a] = float(k[2 + a]);
      }
      if (P > 0) {
        if (it.mesh < 0 || size_t(it.mesh) >= model_points_m_.size()) fail("rmtrack: item {} has mesh {}", b, it.mesh);
        if (!(it.diameter_m > 0)) fail("rmtrack: item {} has diameter {} m", b, it.diameter_m);
        const double inv_d = 1.0 / it.diameter_m;
        for (size_t p = 0; p < P; ++p) {
          const Eigen::Vector3d& x = model_points_m_[size_t(it.mesh)][p];
          const Eigen::Vector3d q = it.source.R * x * inv_d, y = (it.target->R * x + it.target->t_m) * inv_d;
          for (int a = 0; a < 3; ++a) pm_source[(b * P + p) * 3 + size_t(a)] = float(q[a]), pm_target[(b * P + p) * 3 + size_t(a)] = float(y[a]);
        }
        for (int a = 0; a < 3; ++a) pm_translation[b * 3 + size_t(a)] = float(it.source.t_m[a] * inv_d);
        pm_depth[b] = float(it.source.t_m.z() * inv_d);
      }
    }
  }
  if (frames_changed) step_->upload(frames_, frame_data_);
  step_->upload_int(mesh_ids_, ids);
  step_->upload(poses_, poses);
  step_->upload(intrinsics_, intrinsics);
  step_->upload(crops_, crops);
  if (labels_.valid()) step_->upload(labels_, labels);
  if (options_.synthetic_frames) {
    step_->upload(target_poses_, target_poses);
    step_->upload(background_windows_, background_windows);
    step_->upload(light_, light);
    step_->upload(synthetic_select_, select);
  }
  if (P > 0) {
    step_->upload(point_matching_.source_points, pm_source);
    step_->upload(point_matching_.source_translation, pm_translation);
    step_->upload(point_matching_.source_depth, pm_depth);
    step_->upload(point_matching_.target_points, pm_target);
  }
  if (flow_loss_.valid()) {
    step_->upload(flow_inputs_.rotation, flow_rotation);
    step_->upload(flow_inputs_.translation, flow_translation);
    step_->upload(flow_inputs_.focal, flow_focal);
    step_->upload(flow_inputs_.centre, flow_centre);
  }
  step_->run();
  return options_.training ? step_->read_scalar(loss_) : 0.0f;
}

double RmtrackPipeline::zero_prediction_loss(const std::vector<RmtrackItem>& items) const {
  double loss = 0;
  for (const RmtrackItem& it : items) {
    if (!it.target) fail("rmtrack: zero_prediction_loss needs items with a target pose");
    if (options_.loss != RmtrackLoss::PointMatching) {
      const rmtrack::Label label = network_label(it, model_config_.translation_output_scale);
      for (size_t k = 0; k < 6; ++k) loss += label[k] * label[k] / double(6 * items.size());
    }
    if (options_.loss != RmtrackLoss::Label)
      loss += point_matching_error(it.source, rmtrack::Label{}, *it.target, model_points_m_.at(size_t(it.mesh)),
                                            it.diameter_m) /
              double(items.size());
  }
  return loss;
}

rmtrack::ViewFieldWindow RmtrackPipeline::window(const RmtrackItem& item) const {
  return rmtrack::view_field_crop(item.source.t_m, item.K, item.diameter_m, options_.crop_scale);
}

std::vector<rmtrack::FlowPoseResult> RmtrackPipeline::flow_fits(const std::vector<RmtrackItem>& items) const {
  if (!predicted_flow_.valid()) fail("rmtrack: flow fits need an inference step of a model with the flow head");
  const int S = int(model_config_.input_size);
  const size_t cells = size_t(S / 8) * size_t(S / 8), plane = size_t(S) * size_t(S);
  const std::vector<float> flow = step_->read(predicted_flow_), xyz = step_->read(rendered_xyz_),
                           mask = step_->read(rendered_mask_);
  auto part = [](const std::vector<float>& v, size_t b, size_t n) {
    return std::vector<float>(v.begin() + std::ptrdiff_t(b * n), v.begin() + std::ptrdiff_t((b + 1) * n));
  };
  std::vector<rmtrack::FlowPoseResult> out;
  for (size_t b = 0; b < items.size() && b < size_t(options_.batch); ++b)
    out.push_back(rmtrack::pose_from_flow(items[b].source,
                                          rmtrack::crop_intrinsics(items[b].K, window(items[b]), S),
                                          part(flow, b, 2 * cells), part(xyz, b, 3 * plane), part(mask, b, plane), S));
  return out;
}

float RmtrackPipeline::render_loss() const {
  return render_loss_.valid() ? step_->read_scalar(render_loss_) : 0.0f;
}

float RmtrackPipeline::flow_loss() const { return flow_loss_.valid() ? step_->read_scalar(flow_loss_) : 0.0f; }

float RmtrackPipeline::zero_flow_loss() const {
  return zero_flow_loss_.valid() ? step_->read_scalar(zero_flow_loss_) : 0.0f;
}

std::vector<rmtrack::Label> RmtrackPipeline::predictions() const {
  const std::vector<float> raw = step_->read(prediction_);
  std::vector<rmtrack::Label> out(size_t(options_.batch));
  for (size_t b = 0; b < out.size(); ++b)
    for (size_t k = 0; k < 6; ++k)
      out[b][k] = k < 3 ? double(raw[b * 6 + k]) : double(raw[b * 6 + k]) / model_config_.translation_output_scale;
  return out;
}

std::vector<rmtrack::Pose> RmtrackPipeline::refined(const std::vector<RmtrackItem>& items) const {
  const std::vector<rmtrack::Label> labels = predictions();
  std::vector<rmtrack::Pose> out;
  for (size_t b = 0; b < items.size() && b < labels.size(); ++b)
    out.push_back(rmtrack::apply_pose_label(items[b].source, labels[b]));
  return out;
}

}  // namespace vkp
