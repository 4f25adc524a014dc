#pragma once
// Scoring estimates against a dataset's ground truth with data/metrics.h (what `vkpose eval` runs):
// - BOP: every ground-truth instance of a split gets the estimate of its (scene, image, object) with the highest
//   score (several instances of one object in an image: estimates by descending score, each to the nearest free
//   instance by translation); instances without one count as missed (every error +inf). Estimates that match no
//   instance are counted and ignored.
// - Camera relocalisation (Cambridge Landmarks, Event Camera Dataset): predicted poses in the same file format as
//   the ground truth, matched by image name or by timestamp; translation error between camera positions (m),
//   rotation error 2 acos(|<q, q^>|) (degrees).
#include <string>
#include <vector>

#include "data/bop.h"
#include "data/metrics.h"

namespace vkp::eval {

struct BopEvalSummary {
  metrics::PoseReport report;
  std::vector<metrics::FrameErrors> frames;
  std::vector<std::string> object_names;  // by position in report.objects
  size_t instances = 0, matched = 0, missed = 0, unmatched_estimates = 0;
};

// symmetric_obj_ids: ADD-S in ADD(-S) for these; empty means the objects whose models_info declares a symmetry.
BopEvalSummary evaluate_bop(const std::string& dataset_root, const std::string& split,
                            const std::vector<bop::PoseEstimate>& estimates, metrics::EvalConfig config,
                            bool symmetric_from_models_info = true);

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
