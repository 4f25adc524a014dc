#pragma once
// Scoring estimates against a dataset's ground truth with data/metrics.h (what `vkpose eval` runs):
// - BOP, as the BOP toolkit's scripts/eval_calc_errors.py and eval_calc_scores.py (localization, n_top = -1):
//   * A ground-truth instance is valid when its visib_fract (scene_gt_info.json) >= min_visib_fract; invalid ones
//     are neither counted nor matched. Each (scene, image, object) with n valid instances is a target (the
//     toolkit's test targets, inst_count = n, as its get_im_targets makes them): of its estimates only the n with
//     the highest scores are kept (sorted stably, so equal scores keep file order, as Python's sorted), the rest
//     and the estimates of non-targets are left out.
//   * The rates (ADD, ADD-S, ADD(-S) at 0.1 d, Proj2D at 5 px, 5cm5deg): for each metric and its threshold
//     separately, pose_matching.match_poses: the kept estimates in descending score order each take the not yet
//     matched valid instance with the least error among those strictly below the threshold (two-element errors:
//     both below, and "least" is both lower than the best so far; ties go to the first instance in file order);
//     an estimate with nothing below the threshold takes nothing. Rate = matched valid instances / valid
//     instances (the toolkit's recall per object, and pooled).
//   * The other statistics (median / mean errors, the AUCs, report frames, the plots) are not toolkit figures: one
//     fixed assignment, the kept estimates by descending score each to the unmatched valid instance of least
//     ADD(-S) error (no threshold, first instance on ties); valid instances left without one count as missed
//     (every error +inf).
// - Camera relocalisation (Cambridge Landmarks, Event Camera Dataset): predicted poses in the same file format as
//   the ground truth, matched by image name or by timestamp; translation error between camera positions (m),
//   rotation error 2 acos(|<q, q^>|) (degrees). Not toolkit figures.
#include <string>
#include <vector>

#include "data/bop.h"
#include "data/metrics.h"

namespace vkp::eval {

struct BopEvalSummary {
  metrics::PoseReport report;
  std::vector<metrics::FrameErrors> frames;
  std::vector<std::string> object_names;  // by position in report.objects
  // instances: the valid ones scored; matched / missed: with or without an estimate in the fixed assignment;
  // ignored_instances: visib_fract below the minimum; unmatched_estimates: left out (beyond the top n of their
  // target, or for an object with no valid instance in that image).
  size_t instances = 0, matched = 0, missed = 0, ignored_instances = 0, unmatched_estimates = 0;
};

// config.symmetric_obj_ids: ADD-S in ADD(-S) for these; with symmetric_from_models_info also the objects whose
// models_info declares a symmetry. min_visib_fract > 0 needs scene_gt_info.json in every scene (BOP19's test
// targets use 0.1; 0 counts every instance).
BopEvalSummary evaluate_bop(const std::string& dataset_root, const std::string& split,
                            const std::vector<bop::PoseEstimate>& estimates, metrics::EvalConfig config,
                            bool symmetric_from_models_info = true, double min_visib_fract = 0.0);

struct CameraPose {
  std::string key;  // image name, or the timestamp as text
  double t_s = 0;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};
// Reads Cambridge dataset_*.txt (key = image) or Event Camera Dataset groundtruth.txt (key = timestamp).
std::vector<CameraPose> read_camera_poses(const std::string& path, const std::string& format);

struct RelocalizationSummary {
  metrics::PoseReport report;  // one row ("camera"), translation and rotation statistics only
  std::vector<metrics::FrameErrors> frames;
  size_t ground_truth = 0, matched = 0, missed = 0;
};
// Cambridge: by image name; events: the prediction nearest in time within time_tolerance_s.
RelocalizationSummary evaluate_relocalization(const std::vector<CameraPose>& ground_truth,
                                              const std::vector<CameraPose>& predicted, const std::string& format,
                                              double time_tolerance_s = 1e-3);

// PNG plots of a run into `dir`: accuracy_<metric>.png curves (per object) and histogram_<error>.png.
void write_bop_plots(const std::string& dir, const BopEvalSummary& summary);
void write_relocalization_plots(const std::string& dir, const RelocalizationSummary& summary);

}  // namespace vkp::eval
