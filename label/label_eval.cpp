// Scoring a labeling against the ground truth (label_eval.h).
#include "label/label_eval.h"

#include <algorithm>

#include "data/metrics.h"
#include "render/mesh.h"
#include "runtime/error.h"

namespace vkp::label {

namespace {

Eigen::Isometry3d pose_of(const bop::GtInstance& g) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = g.R_m2c;
  T.translation() = g.t_m2c_m;
  return T;
}

const bop::GtInstance* find_object(const std::vector<bop::GtInstance>& instances, int obj_id) {
  for (const bop::GtInstance& g : instances)
    if (g.obj_id == obj_id) return &g;
  return nullptr;
}

struct Accumulator {
  double sum = 0, max = 0;
  size_t count = 0;
  void add(double v) { sum += v, max = std::max(max, v), ++count; }
  double mean() const { return count ? sum / double(count) : 0; }
};

}  // namespace

ModelPoints load_model_points(const std::string& models_dir, const std::vector<int>& obj_ids, size_t max_points) {
  ModelPoints models;
  for (int id : obj_ids) {
    if (models.count(id)) continue;
    const std::string path = fmt::format("{}/obj_{:06d}.ply", models_dir, id);
    const Mesh mesh = load_mesh(path);
    const size_t step = std::max<size_t>(1, mesh.vertex_count() / max_points);
    std::vector<Eigen::Vector3d>& points = models[id];
    for (size_t v = 0; v < mesh.vertex_count(); v += step)
      points.emplace_back(Eigen::Vector3d(mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]) *
                          1e-3);
  }
  return models;
}

StageErrors score_stage(const std::string& name, const std::vector<int>& im_ids,
                        const std::vector<Eigen::Isometry3d>& world_from_frame, const bop::SceneGt& labels,
                        const bop::SceneGt& gt, const ModelPoints& models) {
  StageErrors e;
  e.name = name;
  if (im_ids.empty()) return e;
  auto gt_of = [&](int im_id) -> const std::vector<bop::GtInstance>& {
    const auto it = gt.find(im_id);
    if (it == gt.end() || it->second.empty()) fail("score: frame {} has no ground truth", im_id);
    return it->second;
  };
  const bop::GtInstance reference = gt_of(im_ids[0])[0];
  Accumulator traj_mm, traj_deg, add_mm, rot_deg;
  for (size_t i = 0; i < im_ids.size() && i < world_from_frame.size(); ++i) {
    const std::vector<bop::GtInstance>& truth = gt_of(im_ids[i]);
    const bop::GtInstance* same = find_object(truth, reference.obj_id);
    if (!same) fail("score: frame {} has no ground truth of object {}", im_ids[i], reference.obj_id);
    const Eigen::Isometry3d gt_world_from_frame = pose_of(reference) * pose_of(*same).inverse();
    const Eigen::Isometry3d error = gt_world_from_frame.inverse() * world_from_frame[i];
    const double error_deg = rotation_angle_deg(error);
    traj_mm.add(error.translation().norm() * 1e3);
    traj_deg.add(error_deg);
    e.frame_translation_error_m.push_back(error.translation());
    e.frame_rotation_error_deg.push_back(error_deg);
    const auto label = labels.find(im_ids[i]);
    if (label == labels.end()) continue;
    for (const bop::GtInstance& estimate : label->second) {
      const bop::GtInstance* g = find_object(truth, estimate.obj_id);
      if (!g) fail("score: frame {} has no ground truth of object {}", im_ids[i], estimate.obj_id);
      const auto model = models.find(estimate.obj_id);
      if (model == models.end()) fail("score: no model points of object {}", estimate.obj_id);
      const metrics::Pose gt_pose{g->R_m2c, g->t_m2c_m}, est_pose{estimate.R_m2c, estimate.t_m2c_m};
      add_mm.add(metrics::add_m(model->second, gt_pose, est_pose) * 1e3);
      rot_deg.add(metrics::rotation_error_deg(g->R_m2c, estimate.R_m2c));
    }
  }
  e.trajectory_mean_mm = traj_mm.mean(), e.trajectory_max_mm = traj_mm.max;
  e.trajectory_mean_deg = traj_deg.mean(), e.trajectory_max_deg = traj_deg.max;
  e.label_add_mean_mm = add_mm.mean(), e.label_add_max_mm = add_mm.max;
  e.label_rotation_mean_deg = rot_deg.mean(), e.label_rotation_max_deg = rot_deg.max;
  return e;
}

}  // namespace vkp::label
