#pragma once
// Pose metrics with the conventions of the BOP toolkit (github.com/thodan/bop_toolkit), PoseCNN and DeepIM
// (docs/evaluation.md). Units: metres, pixels, degrees; the toolkit works in the files' millimetres, and
// every threshold here compares the same ratio (an error over the diameter, both in metres, is the toolkit's
// error over the diameter in mm). A pose maps model (or world) points into the camera: x = R p + t. The points
// p_i are every vertex of the model's PLY as stored (bop::read_model_points_m, as the toolkit's inout.load_ply).
//   ADD      mean_i ||(R p_i + t) - (R^ p_i + t^)||                     toolkit pose_error.add
//   ADD-S    mean_i min_j ||(R p_i + t) - (R^ p_j + t^)||  (a nanoflann k-d tree; pose_error.adi)
//   ADD(-S)  ADD-S for the objects in the configured symmetric list, ADD otherwise
//            (the toolkit's "ad" error with its symmetric_obj_ids)
//            Correct when error / diameter < 0.1 (diameter from models_info.json; eval_calc_scores.py divides
//            the error by the diameter, then compares with 0.1). As eval_calc_errors.py does, ADD and ADD-S count
//            as +inf when the bounding spheres do not overlap (||t^ - t|| >= diameter): see sphere_checked.
//   Proj2D   mean_i ||pi(K (R p_i + t)) - pi(K (R^ p_i + t^))|| px; correct below 5 px   pose_error.proj
//            (vkpose gives +inf when a point is at or behind the camera, where the toolkit divides by its z)
//   re       acos(clamp((trace(R^ R^T) - 1) / 2, -1, 1)) in degrees     pose_error.re (same clamp)
//   te       ||t - t^||                                                  pose_error.te
//   5cm5deg  te < 5 cm and re < 5 degrees: the toolkit's "rete" error matched with both elements below their
//            thresholds. Its eval_calc_scores.py default, [5.0, 5.0] "[deg, cm]", compares te in the files' mm,
//            i.e. 5 mm; --correct_th_rete=5,50 reproduces vkpose's 5 cm.
//   AUC      PoseCNN's area under accuracy-vs-threshold for 0..10 cm absolute (its VOCap, see auc_posecnn); not a
//            toolkit figure.
// Rates: PoseEvaluator::add counts a frame correct when its own errors are below the thresholds; vkpose eval bop
// instead decides with the toolkit's per-threshold matching of several estimates to several instances
// (pose_eval.h, pose_matching.match_poses) and hands the verdicts in with add_frame. The other statistics
// (median / mean / RMS errors, the AUCs, the plots) are not toolkit figures; they use the errors of one fixed
// assignment (pose_eval.h).
// Rotation error, in degrees, is the angle of R^ R^T, which is 2 acos(|<q, q^>|) for the unit quaternions of the
// two rotations (q and -q are the same rotation). Cameras relocalised from quaternions (Event Camera Dataset,
// Cambridge) use the quaternion form directly; PoseNet's own script drops the factor 2, we do not.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace vkp::metrics {

struct Pose {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_m = Eigen::Vector3d::Zero();
};

using Points = std::vector<Eigen::Vector3d>;  // model points in metres

double add_m(const Points& points, const Pose& gt, const Pose& est);
double proj2d_px(const Points& points, const Eigen::Matrix3d& K, const Pose& gt, const Pose& est);  // inf if z <= 0
double translation_error_m(const Eigen::Vector3d& t_gt, const Eigen::Vector3d& t_est);
// ADD or ADD-S as the toolkit's eval_calc_errors.py scores it: +inf when the two bounding spheres do not overlap
// (translation error >= diameter), the error otherwise. For the verdicts only: reported errors stay plain.
double sphere_checked(double add_m, double translation_m, double diameter_m);
double rotation_error_deg(const Eigen::Matrix3d& R_gt, const Eigen::Matrix3d& R_est);
double rotation_error_deg(const Eigen::Quaterniond& q_gt, const Eigen::Quaterniond& q_est);  // 2 acos(|<q, q^>|)

// The model points and a k-d tree over them, built once per object: ADD-S queries each ground-truth point's
// nearest estimated point in the model frame (R^T (x - t^)), so the tree never needs rebuilding per pose.
class ModelPoints {
 public:
  explicit ModelPoints(Points points_m);
  ~ModelPoints();
  ModelPoints(ModelPoints&&) noexcept;
  ModelPoints& operator=(ModelPoints&&) noexcept;
  const Points& points() const { return points_; }
  double adds_m(const Pose& gt, const Pose& est) const;

 private:
  struct Tree;
  Points points_;
  std::unique_ptr<Tree> tree_;
};

// Fraction of `errors` strictly below `threshold` (0 for none).
double accuracy_below(const std::vector<double>& errors, double threshold);
// PoseCNN's AUC (YCB_Video_toolbox VOCap): errors above max_m count as misses; with the finite errors sorted,
// d_1 <= ... <= d_n out of N, the area is sum_i (d_i - d_{i-1}) i/N + (max_m - d_n) n/N, divided by max_m.
// This is the curve's upper step sum (it credits i/N from d_{i-1} on), which is what the YCB-V tables report.
double auc_posecnn(const std::vector<double>& errors_m, double max_m = 0.10);
inline constexpr double kNotApplicable = std::numeric_limits<double>::quiet_NaN();
struct ErrorStats {
  double median = kNotApplicable, mean = kNotApplicable;
  double rms = kNotApplicable;  // sqrt(mean of squares): the camera-pose CNN paper's RMSE
};
ErrorStats error_stats(std::vector<double> values);  // NaN for an empty list

// Symmetric-object conventions (the BOP toolkit's list and PoseCNN's differ): pick the list of the table being
// compared.
std::set<int> ycbv_symmetric_ids_bop();      // 1, 13, 14, 16, 18, 19, 20, 21
std::set<int> ycbv_symmetric_ids_posecnn();  // 024_bowl, 036_wood_block, 051/052 clamps, 061_foam_brick
std::set<int> linemod_symmetric_ids();       // eggbox (10), glue (11)

struct ObjectModel {
  int obj_id = 0;
  std::string name;       // for tables; "obj_<id>" when empty
  double diameter_m = 0;  // 0: accuracy at 0.1 diameter is not reported
  Points points_m;        // empty: ADD, ADD-S, Proj2D and the AUCs are not reported (camera relocalisation)
};

struct EvalConfig {
  std::set<int> symmetric_obj_ids;        // ADD-S in ADD(-S) for these
  std::set<std::string> symmetric_names;  // ... and for objects with these names
  double diameter_fraction = 0.1;
  double proj2d_threshold_px = 5.0;
  double auc_max_m = 0.10;
  double translation_threshold_m = 0.05, rotation_threshold_deg = 5.0;
};

// Whether a frame counts for each rate. add_s is ADD(-S); pose_5cm5deg is te and re below their thresholds.
struct Correct {
  bool add = false, adds = false, add_s = false, proj2d = false, pose_5cm5deg = false;
};

// The errors of one estimate; NaN where the metric does not apply, +inf for a missed detection; and the verdicts
// the rates count.
struct FrameErrors {
  int obj_id = 0;
  double add_m = kNotApplicable, adds_m = kNotApplicable, proj2d_px = kNotApplicable;
  double translation_m = kNotApplicable, rotation_deg = kNotApplicable;
  Correct correct;
};

// One row of a report. Rates are fractions in [0, 1]; NaN where not applicable.
struct ObjectReport {
  int obj_id = 0;
  std::string name;
  size_t frames = 0;
  bool symmetric = false;
  double add_accuracy = kNotApplicable, adds_accuracy = kNotApplicable,  // below diameter_fraction * diameter
      add_s_accuracy = kNotApplicable;
  double proj2d_accuracy = kNotApplicable;
  double auc_add = kNotApplicable, auc_adds = kNotApplicable, auc_add_s = kNotApplicable;
  double accuracy_5cm5deg = kNotApplicable;
  ErrorStats translation_m, rotation_deg, add_m;
};

struct PoseReport {
  EvalConfig config;
  std::vector<ObjectReport> objects;  // by object id
  // The mean of the per-object rows (LINEMOD tables; the toolkit's mean_obj_recall, except that the toolkit also
  // averages in, as 0, the objects of models_info.json that have no instance in the split).
  ObjectReport mean;
  ObjectReport all;  // every frame pooled (YCB-V "ALL"; the toolkit's recall)
  // Paper-style table: one row per object, then mean and all; columns that are NaN everywhere are left out.
  std::string table() const;
  // The same numbers; null where a metric does not apply or is infinite (a missed detection in a mean).
  std::string json() const;
  void write_json(const std::string& path) const;
};

class PoseEvaluator {
 public:
  PoseEvaluator(std::vector<ObjectModel> models, EvalConfig config);
  ~PoseEvaluator();
  // The errors of `est` against `gt`, with the verdicts of correct_by_threshold. K, when given, enables Proj2D.
  // An unknown obj_id is an error.
  FrameErrors errors(int obj_id, const Pose& gt, const Pose& est, const std::optional<Eigen::Matrix3d>& K = {}) const;
  // Each rate's threshold on the frame's own errors: error / diameter < diameter_fraction (sphere_checked),
  // Proj2D < proj2d_threshold_px, te < translation_threshold_m and re < rotation_threshold_deg.
  Correct correct_by_threshold(const FrameErrors& f) const;
  const FrameErrors& add(int obj_id, const Pose& gt, const Pose& est, const std::optional<Eigen::Matrix3d>& K = {});
  const FrameErrors& add_missed(int obj_id);  // a frame with no estimate: every error +inf, nothing correct
  // A frame whose verdicts the caller decided (vkpose eval bop: the toolkit's matching, pose_eval.h).
  const FrameErrors& add_frame(const FrameErrors& f);
  const std::vector<FrameErrors>& frames() const { return frames_; }
  PoseReport report() const;
  bool symmetric(int obj_id) const;

 private:
  struct Object;
  const Object& object(int obj_id) const;
  std::vector<Object> objects_;
  EvalConfig config_;
  std::vector<FrameErrors> frames_;
};

}  // namespace vkp::metrics
