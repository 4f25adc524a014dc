// Scoring estimates against dataset ground truth (see pose_eval.h).
#include "data/pose_eval.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <map>
#include <tuple>

#include "data/cambridge.h"
#include "data/event_camera.h"
#include "data/plots.h"
#include "runtime/error.h"

namespace vkp::eval {

namespace fs = std::filesystem;

namespace {

// One target of the split: a (scene, image, object) with its valid instances (file order) and its kept estimates
// (descending score, at most one per instance).
struct Target {
  Eigen::Matrix3d K;
  std::vector<metrics::Pose> gt;
  std::vector<const bop::PoseEstimate*> estimates;
};
using TargetKey = std::tuple<int, int, int>;  // scene, image, object

// A metric's error for pose_matching.match_poses: one element, or two for 5cm5deg (rotation, translation).
using MatchError = std::array<double, 2>;

// pose_matching.match_poses over one target: errors[e][g] of the estimates (descending score) against the
// instances; each estimate takes the untaken instance whose elements are all below the best so far, starting from
// the thresholds (so strictly below them; the first instance wins ties). Returns which instances were taken.
std::vector<bool> match_poses(const std::vector<std::vector<MatchError>>& errors, size_t instances,
                              const MatchError& thresholds, size_t elements) {
  std::vector<bool> taken(instances, false);
  for (const std::vector<MatchError>& row : errors) {
    size_t best = instances;
    MatchError best_error = thresholds;
    for (size_t g = 0; g < instances; ++g) {
      if (taken[g]) continue;
      bool lower = true;
      for (size_t i = 0; i < elements; ++i) lower = lower && row[g][i] < best_error[i];
      if (lower) best = g, best_error = row[g];
    }
    if (best < instances) taken[best] = true;
  }
  return taken;
}

// The fixed assignment of the statistics (pose_eval.h): estimates in order, each to the untaken instance of least
// ADD(-S) error. Returns the estimate of each instance, or -1.
std::vector<int> assign_by_least_error(const std::vector<std::vector<double>>& add_s, size_t instances) {
  std::vector<int> estimate_of(instances, -1);
  for (size_t e = 0; e < add_s.size(); ++e) {
    size_t best = instances;
    for (size_t g = 0; g < instances; ++g)
      if (estimate_of[g] < 0 && (best == instances || add_s[e][g] < add_s[e][best])) best = g;
    if (best < instances) estimate_of[best] = int(e);
  }
  return estimate_of;
}

// Every scored instance of one target, into the evaluator: the fixed assignment's errors, the toolkit's matching's
// verdicts. Returns how many instances have an estimate.
size_t score_target(const Target& t, int obj_id, double diameter_m, const metrics::EvalConfig& c,
                    metrics::PoseEvaluator& evaluator) {
  const size_t n = t.gt.size();
  const bool sym = evaluator.symmetric(obj_id);
  std::vector<std::vector<metrics::FrameErrors>> errors;
  for (const bop::PoseEstimate* e : t.estimates) {
    errors.emplace_back();
    for (const metrics::Pose& gt : t.gt) errors.back().push_back(evaluator.errors(obj_id, gt, {e->R, e->t_m}, t.K));
  }
  // One metric's verdicts: the estimates' errors against every instance, matched below `thresholds`.
  auto matched = [&](auto error_of, MatchError thresholds, size_t elements) {
    std::vector<std::vector<MatchError>> m;
    for (const auto& row : errors) {
      m.emplace_back();
      for (const metrics::FrameErrors& f : row) m.back().push_back(error_of(f));
    }
    return match_poses(m, n, thresholds, elements);
  };
  // ADD and ADD-S as the toolkit thresholds them: over the diameter, +inf where the spheres do not overlap.
  auto relative = [&](double add_m, const metrics::FrameErrors& f) {
    return diameter_m > 0 ? metrics::sphere_checked(add_m, f.translation_m, diameter_m) / diameter_m : INFINITY;
  };
  const MatchError relative_threshold{c.diameter_fraction, 0};
  const std::vector<bool> add =
      matched([&](const metrics::FrameErrors& f) { return MatchError{relative(f.add_m, f), 0}; }, relative_threshold, 1);
  const std::vector<bool> adds = matched(
      [&](const metrics::FrameErrors& f) { return MatchError{relative(f.adds_m, f), 0}; }, relative_threshold, 1);
  const std::vector<bool> add_s = sym ? adds : add;
  const std::vector<bool> proj = matched([](const metrics::FrameErrors& f) { return MatchError{f.proj2d_px, 0}; },
                                         {c.proj2d_threshold_px, 0}, 1);
  const std::vector<bool> rete =
      matched([](const metrics::FrameErrors& f) { return MatchError{f.rotation_deg, f.translation_m}; },
              {c.rotation_threshold_deg, c.translation_threshold_m}, 2);

  std::vector<std::vector<double>> add_s_m;
  for (const auto& row : errors) {
    add_s_m.emplace_back();
    for (const metrics::FrameErrors& f : row) add_s_m.back().push_back(sym ? f.adds_m : f.add_m);
  }
  const std::vector<int> estimate_of = assign_by_least_error(add_s_m, n);
  size_t with_estimate = 0;
  for (size_t g = 0; g < n; ++g) {
    metrics::FrameErrors f{obj_id, INFINITY, INFINITY, INFINITY, INFINITY, INFINITY};  // missed
    if (estimate_of[g] >= 0) f = errors[size_t(estimate_of[g])][g], ++with_estimate;
    f.correct = {add[g], adds[g], add_s[g], proj[g], rete[g]};
    evaluator.add_frame(f);
  }
  return with_estimate;
}

}  // namespace

BopEvalSummary evaluate_bop(const std::string& dataset_root, const std::string& split,
                            const std::vector<bop::PoseEstimate>& estimates, metrics::EvalConfig config,
                            bool symmetric_from_models_info, double min_visib_fract) {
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

  // The targets: valid instances by (scene, image, object), in file order.
  BopEvalSummary summary;
  std::map<TargetKey, Target> targets;
  for (int scene_id : scene_ids) {
    const std::string dir = bop::scene_dir(dataset_root, split, scene_id);
    const bop::Scene scene = bop::read_scene(dir);
    if (min_visib_fract > 0 && !scene.gt.empty() && scene.gt_info.empty())
      fail("eval bop: {} has no scene_gt_info.json, which a minimum visible fraction of {} needs", dir,
           min_visib_fract);
    for (const auto& [im_id, list] : scene.gt)
      for (size_t g = 0; g < list.size(); ++g) {
        if (min_visib_fract > 0 && scene.gt_info.at(im_id)[g].visib_fract < min_visib_fract) {
          ++summary.ignored_instances;
          continue;
        }
        Target& t = targets[{scene_id, im_id, list[g].obj_id}];
        t.K = scene.camera.at(im_id).K;
        t.gt.push_back({list[g].R_m2c, list[g].t_m2c_m});
      }
  }
  // Each target keeps its top n estimates by score (a stable sort: equal scores keep file order).
  for (const bop::PoseEstimate& e : estimates) {
    auto it = targets.find({e.scene_id, e.im_id, e.obj_id});
    if (it != targets.end()) it->second.estimates.push_back(&e);
  }
  size_t kept = 0;
  for (auto& [key, t] : targets) {
    std::stable_sort(t.estimates.begin(), t.estimates.end(), [](auto* a, auto* b) { return a->score > b->score; });
    if (t.estimates.size() > t.gt.size()) t.estimates.resize(t.gt.size());
    kept += t.estimates.size();
  }
  summary.unmatched_estimates = estimates.size() - kept;

  std::set<int> used_objects;
  for (const auto& [key, t] : targets) used_objects.insert(std::get<2>(key));
  std::vector<metrics::ObjectModel> models;
  for (int obj_id : used_objects) {
    auto it = info.find(obj_id);
    if (it == info.end())
      fail("eval bop: object {} is annotated in {} but not in {}", obj_id, split_dir.string(),
           bop::models_info_path(dataset_root));
    metrics::ObjectModel m;
    m.obj_id = obj_id;
    m.diameter_m = it->second.diameter_m;
    m.points_m = bop::read_model_points_m(dataset_root, obj_id);
    if (symmetric_from_models_info && it->second.symmetric()) config.symmetric_obj_ids.insert(obj_id);
    models.push_back(std::move(m));
  }
  metrics::PoseEvaluator evaluator(std::move(models), config);
  for (const auto& [key, t] : targets) {
    const int obj_id = std::get<2>(key);
    summary.matched += score_target(t, obj_id, info.at(obj_id).diameter_m, config, evaluator);
    summary.instances += t.gt.size();
  }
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
