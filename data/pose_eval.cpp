// Scoring estimates against dataset ground truth (see pose_eval.h).
#include "data/pose_eval.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <tuple>

#include "data/cambridge.h"
#include "data/event_camera.h"
#include "data/plots.h"
#include "render/mesh.h"
#include "runtime/error.h"

namespace vkp::eval {

namespace fs = std::filesystem;

BopEvalSummary evaluate_bop(const std::string& dataset_root, const std::string& split,
                            const std::vector<bop::PoseEstimate>& estimates, metrics::EvalConfig config,
                            bool symmetric_from_models_info) {
  const bop::ModelsInfo info = bop::read_models_info(bop::models_info_path(dataset_root));
  const fs::path split_dir = fs::path(dataset_root) / split;
  if (!fs::is_directory(split_dir)) fail("eval bop: {} is not a directory (--split {})", split_dir.string(), split);
  std::vector<int> scene_ids;
  for (const auto& entry : fs::directory_iterator(split_dir)) {
    const std::string name = entry.path().filename().string();
    if (entry.is_directory() && !name.empty() && std::all_of(name.begin(), name.end(), ::isdigit))
      scene_ids.push_back(std::stoi(name));
  }
  std::sort(scene_ids.begin(), scene_ids.end());
  if (scene_ids.empty()) fail("eval bop: {} holds no scene directories", split_dir.string());

  // Estimates by (scene, image, object), best score first.
  std::map<std::tuple<int, int, int>, std::vector<const bop::PoseEstimate*>> by_key;
  for (const bop::PoseEstimate& e : estimates) by_key[{e.scene_id, e.im_id, e.obj_id}].push_back(&e);
  for (auto& [key, list] : by_key)
    std::stable_sort(list.begin(), list.end(), [](auto* a, auto* b) { return a->score > b->score; });

  struct Instance {
    int scene_id, im_id, obj_id;
    metrics::Pose gt;
    Eigen::Matrix3d K;
  };
  std::vector<Instance> instances;
  std::set<int> used_objects;
  for (int scene_id : scene_ids) {
    const bop::Scene scene = bop::read_scene(bop::scene_dir(dataset_root, split, scene_id));
    for (const auto& [im_id, list] : scene.gt)
      for (const bop::GtInstance& g : list) {
        instances.push_back({scene_id, im_id, g.obj_id, {g.R_m2c, g.t_m2c_m}, scene.camera.at(im_id).K});
        used_objects.insert(g.obj_id);
      }
  }
  std::vector<metrics::ObjectModel> models;
  BopEvalSummary summary;
  for (int obj_id : used_objects) {
    auto it = info.find(obj_id);
    if (it == info.end())
      fail("eval bop: object {} is annotated in {} but not in {}", obj_id, split_dir.string(),
           bop::models_info_path(dataset_root));
    metrics::ObjectModel m;
    m.obj_id = obj_id;
    m.diameter_m = it->second.diameter_m;
    const Mesh mesh = load_mesh(bop::model_path(dataset_root, obj_id));
    for (size_t v = 0; v < mesh.vertex_count(); ++v)
      m.points_m.emplace_back(mesh.positions[3 * v] * 1e-3, mesh.positions[3 * v + 1] * 1e-3,
                              mesh.positions[3 * v + 2] * 1e-3);
    if (symmetric_from_models_info && it->second.symmetric()) config.symmetric_obj_ids.insert(obj_id);
    models.push_back(std::move(m));
  }
  metrics::PoseEvaluator evaluator(std::move(models), config);

  // Match per (scene, image, object): estimates by descending score to the nearest unclaimed instance.
  std::map<std::tuple<int, int, int>, std::vector<size_t>> instances_by_key;
  for (size_t i = 0; i < instances.size(); ++i)
    instances_by_key[{instances[i].scene_id, instances[i].im_id, instances[i].obj_id}].push_back(i);
  std::vector<const bop::PoseEstimate*> match(instances.size(), nullptr);
  for (auto& [key, ids] : instances_by_key) {
    auto found = by_key.find(key);
    if (found == by_key.end()) continue;
    for (const bop::PoseEstimate* e : found->second) {
      size_t best = ids.size();
      double best_d = INFINITY;
      for (size_t j = 0; j < ids.size(); ++j) {
        if (match[ids[j]]) continue;
        const double d = (instances[ids[j]].gt.t_m - e->t_m).norm();
        if (d < best_d) best_d = d, best = j;
      }
      if (best == ids.size()) {
        ++summary.unmatched_estimates;
        continue;
      }
      match[ids[best]] = e;
    }
    by_key.erase(found);
  }
  for (const auto& [key, list] : by_key) summary.unmatched_estimates += list.size();
  for (size_t i = 0; i < instances.size(); ++i) {
    const Instance& in = instances[i];
    if (match[i])
      evaluator.add(in.obj_id, in.gt, {match[i]->R, match[i]->t_m}, in.K);
    else
      evaluator.add_missed(in.obj_id);
  }
  summary.instances = instances.size();
  summary.matched = size_t(std::count_if(match.begin(), match.end(), [](auto* m) { return m != nullptr; }));
  summary.missed = summary.instances - summary.matched;
  summary.report = evaluator.report();
  summary.frames = evaluator.frames();
  for (const metrics::ObjectReport& o : summary.report.objects) summary.object_names.push_back(o.name);
  return summary;
}

std::vector<CameraPose> read_camera_poses(const std::string& path, const std::string& format) {
  std::vector<CameraPose> poses;
  if (format == "cambridge") {
    for (const cambridge::Frame& f : cambridge::read_frames(path)) poses.push_back({f.image, 0.0, f.position_m, f.q});
  } else if (format == "events") {
    for (const event_camera::StampedPose& p : event_camera::read_groundtruth(path))
      poses.push_back({fmt::format("{:.9f}", p.t_s), p.t_s, p.p_m, p.q});
  } else {
    fail("eval relocalization: --format '{}' is not 'cambridge' or 'events'", format);
  }
  return poses;
}

RelocalizationSummary evaluate_relocalization(const std::vector<CameraPose>& ground_truth,
                                              const std::vector<CameraPose>& predicted, const std::string& format,
                                              double time_tolerance_s) {
  metrics::ObjectModel camera;
  camera.obj_id = 0;
  camera.name = "camera";
  metrics::PoseEvaluator evaluator({camera}, {});
  RelocalizationSummary s;
  std::map<std::string, const CameraPose*> by_name;
  std::vector<const CameraPose*> by_time;
  for (const CameraPose& p : predicted) by_name[p.key] = &p, by_time.push_back(&p);
  std::sort(by_time.begin(), by_time.end(), [](auto* a, auto* b) { return a->t_s < b->t_s; });
  for (const CameraPose& g : ground_truth) {
    const CameraPose* est = nullptr;
    if (format == "cambridge") {
      auto it = by_name.find(g.key);
      if (it != by_name.end()) est = it->second;
    } else {
      auto it = std::lower_bound(by_time.begin(), by_time.end(), g.t_s, [](auto* p, double t) { return p->t_s < t; });
      double best = time_tolerance_s;
      for (auto c : {it, it == by_time.begin() ? it : it - 1})
        if (c != by_time.end() && std::abs((*c)->t_s - g.t_s) <= best) best = std::abs((*c)->t_s - g.t_s), est = *c;
    }
    ++s.ground_truth;
    if (!est) {
      evaluator.add_missed(0);
      continue;
    }
    ++s.matched;
    // Position error between camera centres; rotation from the normalised quaternions (the convention of
    // metrics.h: 2 acos(|<q, q^>|)).
    const metrics::Pose gt{g.q.normalized().toRotationMatrix(), g.position_m};
    const metrics::Pose pr{est->q.normalized().toRotationMatrix(), est->position_m};
    evaluator.add(0, gt, pr);
  }
  s.missed = s.ground_truth - s.matched;
  s.report = evaluator.report();
  s.frames = evaluator.frames();
  return s;
}

namespace {

double max_finite(const std::vector<double>& v, double floor_value) {
  double m = 0;
  for (double x : v)
    if (std::isfinite(x)) m = std::max(m, x);
  return std::max(floor_value, m * 1.05);
}

}  // namespace

void write_bop_plots(const std::string& dir, const BopEvalSummary& summary) {
  fs::create_directories(dir);
  auto file = [&](const std::string& name) { return (fs::path(dir) / name).string(); };
  const metrics::PoseReport& r = summary.report;
  std::vector<data::PlotSeries> add_s, adds, translation, rotation, proj;
  std::vector<double> all_t, all_r;
  for (const metrics::ObjectReport& o : r.objects) {
    data::PlotSeries a{o.name + (o.symmetric ? " (ADD-S)" : ""), {}}, s{o.name, {}}, p{o.name, {}};
    for (const metrics::FrameErrors& f : summary.frames) {
      if (f.obj_id != o.obj_id) continue;
      a.errors.push_back(o.symmetric ? f.adds_m : f.add_m);
      s.errors.push_back(f.adds_m);
      p.errors.push_back(f.proj2d_px);
      all_t.push_back(f.translation_m);
      all_r.push_back(f.rotation_deg);
    }
    add_s.push_back(a), adds.push_back(s), proj.push_back(p);
  }
  data::write_accuracy_curves_png(file("accuracy_add_s.png"), add_s, r.config.auc_max_m, "ADD(-S) threshold (m)");
  data::write_accuracy_curves_png(file("accuracy_adds.png"), adds, r.config.auc_max_m, "ADD-S threshold (m)");
  data::write_accuracy_curves_png(file("accuracy_proj2d.png"), proj, 4 * r.config.proj2d_threshold_px,
                                  "Proj2D threshold (px)");
  data::write_error_histogram_png(file("histogram_translation.png"), {{"all objects", all_t}}, max_finite(all_t, 0.01),
                                  30, "translation error (m)");
  data::write_error_histogram_png(file("histogram_rotation.png"), {{"all objects", all_r}}, max_finite(all_r, 1.0), 30,
                                  "rotation error (deg)");
}

void write_relocalization_plots(const std::string& dir, const RelocalizationSummary& summary) {
  fs::create_directories(dir);
  auto file = [&](const std::string& name) { return (fs::path(dir) / name).string(); };
  std::vector<double> t, r;
  for (const metrics::FrameErrors& f : summary.frames) t.push_back(f.translation_m), r.push_back(f.rotation_deg);
  data::write_accuracy_curves_png(file("accuracy_translation.png"), {{"camera", t}}, max_finite(t, 0.01),
                                  "translation threshold (m)");
  data::write_accuracy_curves_png(file("accuracy_rotation.png"), {{"camera", r}}, max_finite(r, 1.0),
                                  "rotation threshold (deg)");
  data::write_error_histogram_png(file("histogram_translation.png"), {{"camera", t}}, max_finite(t, 0.01), 30,
                                  "translation error (m)");
  data::write_error_histogram_png(file("histogram_rotation.png"), {{"camera", r}}, max_finite(r, 1.0), 30,
                                  "rotation error (deg)");
}

}  // namespace vkp::eval
