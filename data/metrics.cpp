#include "data/metrics.h"

#include <algorithm>
#include <cmath>
#include <nanoflann.hpp>
#include <numeric>

#include "runtime/error.h"

namespace vkp::metrics {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDegPerRad = 180.0 / 3.14159265358979323846;

}  // namespace

double add_m(const Points& points, const Pose& gt, const Pose& est) {
  if (points.empty()) vkp::fail("ADD: the model has no points");
  double sum = 0;
  for (const Eigen::Vector3d& p : points) sum += ((gt.R * p + gt.t_m) - (est.R * p + est.t_m)).norm();
  return sum / double(points.size());
}

double proj2d_px(const Points& points, const Eigen::Matrix3d& K, const Pose& gt, const Pose& est) {
  if (points.empty()) vkp::fail("Proj2D: the model has no points");
  double sum = 0;
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector3d a = K * (gt.R * p + gt.t_m), b = K * (est.R * p + est.t_m);
    if (a.z() <= 0 || b.z() <= 0) return kInf;  // behind the camera: no projection, counts as wrong
    sum += (a.hnormalized() - b.hnormalized()).norm();
  }
  return sum / double(points.size());
}

double translation_error_m(const Eigen::Vector3d& t_gt, const Eigen::Vector3d& t_est) { return (t_gt - t_est).norm(); }

double sphere_checked(double add_m, double translation_m, double diameter_m) {
  return translation_m < diameter_m ? add_m : kInf;
}

double rotation_error_deg(const Eigen::Matrix3d& R_gt, const Eigen::Matrix3d& R_est) {
  const double c = std::clamp(((R_est * R_gt.transpose()).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * kDegPerRad;
}

double rotation_error_deg(const Eigen::Quaterniond& q_gt, const Eigen::Quaterniond& q_est) {
  const double d = std::min(1.0, std::abs(q_gt.normalized().dot(q_est.normalized())));
  return 2.0 * std::acos(d) * kDegPerRad;
}

// nanoflann's dataset interface over the model points.
struct ModelPoints::Tree {
  struct Adaptor {
    const Points* points;
    size_t kdtree_get_point_count() const { return points->size(); }
    double kdtree_get_pt(size_t i, size_t dim) const { return (*points)[i][int(dim)]; }
    template <class Box>
    bool kdtree_get_bbox(Box&) const {
      return false;
    }
  };
  using Index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Adaptor>, Adaptor, 3>;
  explicit Tree(const Points* p) : adaptor{p}, index(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10)) {}
  Adaptor adaptor;
  Index index;
};

ModelPoints::ModelPoints(Points points_m) : points_(std::move(points_m)) {
  if (points_.empty()) vkp::fail("ADD-S: the model has no points");
  tree_ = std::make_unique<Tree>(&points_);
}
ModelPoints::~ModelPoints() = default;
// The tree refers to points_ by address, and a moved vector keeps its buffer, but the adaptor holds the address
// of the vector object itself: rebuild it on move.
ModelPoints::ModelPoints(ModelPoints&& o) noexcept : points_(std::move(o.points_)) {
  o.tree_.reset();
  tree_ = std::make_unique<Tree>(&points_);
}
ModelPoints& ModelPoints::operator=(ModelPoints&& o) noexcept {
  points_ = std::move(o.points_);
  o.tree_.reset();
  tree_ = std::make_unique<Tree>(&points_);
  return *this;
}

double ModelPoints::adds_m(const Pose& gt, const Pose& est) const {
  // ||x - (R^ p_j + t^)|| = ||R^T (x - t^) - p_j||: query the model-frame tree with the ground-truth points.
  const Eigen::Matrix3d to_model = est.R.transpose();
  double sum = 0;
  for (const Eigen::Vector3d& p : points_) {
    const Eigen::Vector3d q = to_model * ((gt.R * p + gt.t_m) - est.t_m);
    uint32_t nearest = 0;
    double distance_sq = 0;
    tree_->index.knnSearch(q.data(), 1, &nearest, &distance_sq);
    sum += std::sqrt(distance_sq);
  }
  return sum / double(points_.size());
}

double accuracy_below(const std::vector<double>& errors, double threshold) {
  if (errors.empty()) return 0;
  return double(std::count_if(errors.begin(), errors.end(), [&](double e) { return e < threshold; })) /
         double(errors.size());
}

double auc_posecnn(const std::vector<double>& errors_m, double max_m) {
  if (!(max_m > 0)) vkp::fail("AUC: threshold range {} must be positive", max_m);
  if (errors_m.empty()) return 0;
  std::vector<double> d;
  for (double e : errors_m)
    if (e <= max_m) d.push_back(e);  // NaN and inf fail the comparison: misses
  std::sort(d.begin(), d.end());
  const double N = double(errors_m.size());
  double area = 0, previous = 0;
  for (size_t i = 0; i < d.size(); ++i) {
    area += (d[i] - previous) * double(i + 1) / N;
    previous = d[i];
  }
  area += (max_m - previous) * double(d.size()) / N;
  return area / max_m;
}

ErrorStats error_stats(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  const double median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  double squares = 0;
  for (double x : v) squares += x * x;
  return {median, std::accumulate(v.begin(), v.end(), 0.0) / double(n), std::sqrt(squares / double(n))};
}

std::set<int> ycbv_symmetric_ids_bop() { return {1, 13, 14, 16, 18, 19, 20, 21}; }
std::set<int> ycbv_symmetric_ids_posecnn() { return {13, 16, 19, 20, 21}; }
std::set<int> linemod_symmetric_ids() { return {10, 11}; }

struct PoseEvaluator::Object {
  ObjectModel model;
  std::optional<ModelPoints> points;
};

PoseEvaluator::PoseEvaluator(std::vector<ObjectModel> models, EvalConfig config) : config_(std::move(config)) {
  std::sort(models.begin(), models.end(), [](const auto& a, const auto& b) { return a.obj_id < b.obj_id; });
  for (size_t i = 0; i < models.size(); ++i) {
    if (i > 0 && models[i].obj_id == models[i - 1].obj_id)
      vkp::fail("evaluator: object {} given twice", models[i].obj_id);
    Object o;
    o.model = std::move(models[i]);
    if (o.model.name.empty()) o.model.name = fmt::format("obj_{:06d}", o.model.obj_id);
    if (!o.model.points_m.empty()) o.points.emplace(o.model.points_m);
    objects_.push_back(std::move(o));
  }
}

PoseEvaluator::~PoseEvaluator() = default;

const PoseEvaluator::Object& PoseEvaluator::object(int obj_id) const {
  const auto it = std::lower_bound(objects_.begin(), objects_.end(), obj_id,
                                   [](const Object& o, int id) { return o.model.obj_id < id; });
  if (it == objects_.end() || it->model.obj_id != obj_id) vkp::fail("evaluator: no model for object {}", obj_id);
  return *it;
}

bool PoseEvaluator::symmetric(int obj_id) const {
  const Object& o = object(obj_id);
  return config_.symmetric_obj_ids.count(obj_id) || config_.symmetric_names.count(o.model.name);
}

FrameErrors PoseEvaluator::errors(int obj_id, const Pose& gt, const Pose& est,
                                  const std::optional<Eigen::Matrix3d>& K) const {
  const Object& o = object(obj_id);
  FrameErrors f{obj_id, kNaN, kNaN, kNaN, translation_error_m(gt.t_m, est.t_m), rotation_error_deg(gt.R, est.R)};
  if (o.points) {
    f.add_m = add_m(o.points->points(), gt, est);
    f.adds_m = o.points->adds_m(gt, est);
    if (K) f.proj2d_px = proj2d_px(o.points->points(), *K, gt, est);
  }
  f.correct = correct_by_threshold(f);
  return f;
}

Correct PoseEvaluator::correct_by_threshold(const FrameErrors& f) const {
  const double d = object(f.obj_id).model.diameter_m;
  // The toolkit's form: the error over the diameter against the fraction (NaN and +inf compare false).
  auto below = [&](double e) { return d > 0 && sphere_checked(e, f.translation_m, d) / d < config_.diameter_fraction; };
  Correct c;
  c.add = below(f.add_m);
  c.adds = below(f.adds_m);
  c.add_s = below(symmetric(f.obj_id) ? f.adds_m : f.add_m);
  c.proj2d = f.proj2d_px < config_.proj2d_threshold_px;
  c.pose_5cm5deg = f.translation_m < config_.translation_threshold_m && f.rotation_deg < config_.rotation_threshold_deg;
  return c;
}

const FrameErrors& PoseEvaluator::add(int obj_id, const Pose& gt, const Pose& est,
                                      const std::optional<Eigen::Matrix3d>& K) {
  frames_.push_back(errors(obj_id, gt, est, K));
  return frames_.back();
}

const FrameErrors& PoseEvaluator::add_missed(int obj_id) {
  const Object& o = object(obj_id);
  const double adds = o.points ? kInf : kNaN;
  frames_.push_back({obj_id, adds, adds, adds, kInf, kInf});
  return frames_.back();
}

const FrameErrors& PoseEvaluator::add_frame(const FrameErrors& f) {
  object(f.obj_id);  // an unknown object is an error here too
  frames_.push_back(f);
  return frames_.back();
}

namespace {

// NaN unless every value is a number (a metric applies to all of an object's frames or to none).
double rate(const std::vector<double>& errors, double threshold) {
  for (double e : errors)
    if (std::isnan(e)) return kNaN;
  return errors.empty() ? kNaN : accuracy_below(errors, threshold);
}

double auc(const std::vector<double>& errors, double max_m) {
  for (double e : errors)
    if (std::isnan(e)) return kNaN;
  return errors.empty() ? kNaN : auc_posecnn(errors, max_m);
}

}  // namespace

PoseReport PoseEvaluator::report() const {
  PoseReport r;
  r.config = config_;
  // Verdict columns hold 0 for correct and 1 for wrong (rate() counts those below 0.5), NaN where the metric does not
  // apply.
  struct Columns {
    std::vector<double> add, adds, add_s, add_wrong, adds_wrong, add_s_wrong, proj_wrong, te, re, wrong_5cm5deg;
  };
  auto verdict = [](double error, bool correct) { return std::isnan(error) ? kNaN : correct ? 0.0 : 1.0; };
  auto summarize = [&](const Columns& c, ObjectReport& row, bool diameter_known) {
    row.frames = c.te.size();
    row.add_accuracy = diameter_known ? rate(c.add_wrong, 0.5) : kNaN;
    row.adds_accuracy = diameter_known ? rate(c.adds_wrong, 0.5) : kNaN;
    row.add_s_accuracy = diameter_known ? rate(c.add_s_wrong, 0.5) : kNaN;
    row.proj2d_accuracy = rate(c.proj_wrong, 0.5);
    row.auc_add = auc(c.add, config_.auc_max_m);
    row.auc_adds = auc(c.adds, config_.auc_max_m);
    row.auc_add_s = auc(c.add_s, config_.auc_max_m);
    row.accuracy_5cm5deg = rate(c.wrong_5cm5deg, 0.5);
    row.translation_m = error_stats(c.te);
    row.rotation_deg = error_stats(c.re);
    bool add_known = !c.add.empty();
    for (double e : c.add) add_known = add_known && !std::isnan(e);
    if (add_known) row.add_m = error_stats(c.add);
  };
  Columns all;
  bool all_diameters = true;
  for (const Object& o : objects_) {
    Columns c;
    const bool sym = symmetric(o.model.obj_id);
    for (const FrameErrors& f : frames_) {
      if (f.obj_id != o.model.obj_id) continue;
      const double add_s = sym ? f.adds_m : f.add_m;
      for (Columns* target : {&c, &all}) {
        target->add.push_back(f.add_m);
        target->adds.push_back(f.adds_m);
        target->add_s.push_back(add_s);
        target->add_wrong.push_back(verdict(f.add_m, f.correct.add));
        target->adds_wrong.push_back(verdict(f.adds_m, f.correct.adds));
        target->add_s_wrong.push_back(verdict(add_s, f.correct.add_s));
        target->proj_wrong.push_back(verdict(f.proj2d_px, f.correct.proj2d));
        target->te.push_back(f.translation_m);
        target->re.push_back(f.rotation_deg);
        target->wrong_5cm5deg.push_back(verdict(f.translation_m, f.correct.pose_5cm5deg));
      }
    }
    if (c.te.empty()) continue;
    all_diameters = all_diameters && o.model.diameter_m > 0;
    ObjectReport row;
    row.obj_id = o.model.obj_id;
    row.name = o.model.name;
    row.symmetric = sym;
    summarize(c, row, o.model.diameter_m > 0);
    r.objects.push_back(row);
  }
  r.all.name = "all";
  summarize(all, r.all, all_diameters);
  // The mean row averages the per-object numbers; a column any object lacks is NaN.
  r.mean.name = "mean";
  r.mean.frames = r.all.frames;
  auto mean_of = [&](auto field) {
    if (r.objects.empty()) return kNaN;
    double s = 0;
    for (const ObjectReport& o : r.objects) s += field(o);
    return s / double(r.objects.size());
  };
  r.mean.add_accuracy = mean_of([](const ObjectReport& o) { return o.add_accuracy; });
  r.mean.adds_accuracy = mean_of([](const ObjectReport& o) { return o.adds_accuracy; });
  r.mean.add_s_accuracy = mean_of([](const ObjectReport& o) { return o.add_s_accuracy; });
  r.mean.proj2d_accuracy = mean_of([](const ObjectReport& o) { return o.proj2d_accuracy; });
  r.mean.auc_add = mean_of([](const ObjectReport& o) { return o.auc_add; });
  r.mean.auc_adds = mean_of([](const ObjectReport& o) { return o.auc_adds; });
  r.mean.auc_add_s = mean_of([](const ObjectReport& o) { return o.auc_add_s; });
  r.mean.accuracy_5cm5deg = mean_of([](const ObjectReport& o) { return o.accuracy_5cm5deg; });
  r.mean.translation_m = {mean_of([](const ObjectReport& o) { return o.translation_m.median; }),
                          mean_of([](const ObjectReport& o) { return o.translation_m.mean; }),
                          mean_of([](const ObjectReport& o) { return o.translation_m.rms; })};
  r.mean.rotation_deg = {mean_of([](const ObjectReport& o) { return o.rotation_deg.median; }),
                         mean_of([](const ObjectReport& o) { return o.rotation_deg.mean; }),
                         mean_of([](const ObjectReport& o) { return o.rotation_deg.rms; })};
  r.mean.add_m = {mean_of([](const ObjectReport& o) { return o.add_m.median; }),
                  mean_of([](const ObjectReport& o) { return o.add_m.mean; })};
  return r;
}

}  // namespace vkp::metrics
