#pragma once
// What the BOP pose trainers (PoseLecTr, STPose) share: ImageNet-normalized planar resampling of BOP images, the
// object models the metrics need, the mean-pose baseline, ADD(-S) in diameters, the paper-style comparison table
// and the CPU 6-D rotation.
#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "data/bop.h"
#include "data/metrics.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "trainers/common/validation_split.h"

namespace vkp {

// Bilinear resample of the image region starting at (x0, y0) px with `step_x`, `step_y` px between output pixels to
// width x height, zero outside the image, ImageNet-normalized, planar [3, height, width].
std::vector<float> resample_planar(const data::ImageU8& rgb, double x0, double y0, double step_x, double step_y,
                                   int width, int height);

// Model points (at most ~1000 mesh vertices, metres) and diameters of the objects `obj_ids`, for data/metrics.h.
struct PoseObjects {
  std::vector<metrics::ObjectModel> models;
  metrics::EvalConfig config;  // ADD-S in ADD(-S) for the objects models_info declares symmetric
};
PoseObjects load_pose_objects(const std::string& bop_root, const std::set<int>& obj_ids);

// The rotation nearest (Frobenius) to the mean of rotations whose sum is `sum`: the chordal L2 mean.
Eigen::Matrix3d chordal_mean(const Eigen::Matrix3d& sum);
double median_of(std::vector<double> v);  // metrics::error_stats' median (mean of the middle two); NaN when empty
// ADD(-S) errors in diameters of one evaluator's frames.
std::vector<double> add_s_in_diameters(const metrics::PoseEvaluator& evaluator, const PoseObjects& objects);

// The mean-pose baseline: every held-out instance gets the mean training pose of its object (chordal mean rotation,
// mean translation), the best a model that ignores the image and any box can do; an object never seen in
// training gets the mean over all objects.
class MeanPoseBaseline {
 public:
  void add(int obj_id, const metrics::Pose& pose);
  metrics::Pose predict(int obj_id) const;

 private:
  std::map<int, std::pair<Eigen::Matrix3d, Eigen::Vector3d>> sums_;
  std::map<int, int> counts_;
  Eigen::Matrix3d all_R_ = Eigen::Matrix3d::Zero();
  Eigen::Vector3d all_t_ = Eigen::Vector3d::Zero();
  int all_ = 0;
};

// One epoch of a BOP pose trainer scored on the validation instances (selection and early stopping watch the
// median error), or the selected weights (or a baseline) scored on a split's instances.
struct BopPoseEpochReport {
  int epoch = 0;
  double train_loss = 0, lr = 0;
  double add_accuracy = 0;        // ADD(-S) < 0.1 d over every scored instance
  double add_error_median_d = 0;  // median ADD(-S) error in diameters
  double rotation_error_deg_median = 0, translation_error_m_median = 0;
  double seconds = 0;
};
// Fills the accuracy and median fields of `report` from the frames `evaluator` has scored.
void score_frames(const metrics::PoseEvaluator& evaluator, const PoseObjects& objects, BopPoseEpochReport& report);

struct BopPoseCallbacks {
  std::function<void(int epoch, int step, int steps, float loss, double steps_per_s)> progress;
  std::function<void(const BopPoseEpochReport&)> epoch;
  std::function<void(const std::string&)> message;
};

// Prints messages, progress (every 5 s and at the end of an epoch) and one line per epoch to stdout.
BopPoseCallbacks printing_callbacks();

// The epoch loop of a BOP pose trainer: each epoch sets its learning rate, runs `steps_per_epoch` training steps and
// scores the validation split; the epoch with the lowest median validation ADD(-S) error is selected (its weights
// snapshot from `store` and restored at the end), with early stopping after `patience` epochs without a better one.
struct BopEpochLoop {
  std::string who;  // "stpose", "poselectr": in messages and errors
  int epochs = 1, steps_per_epoch = 1;
  int patience = -1;                                                // -1: never stop early
  std::function<double(int epoch)> begin_epoch;                     // sets the epoch's learning rate, returns it
  std::function<float(int epoch, int step)> train_step;             // one step on the next batch: its loss
  std::function<metrics::PoseReport(BopPoseEpochReport&)> validate;  // scores the validation split into the report
  std::function<void(int epoch, int steps_done)> on_best;           // after each new best epoch (a checkpoint); optional
};
struct BopEpochLoopResult {
  std::vector<float> losses;               // every step's
  std::vector<BopPoseEpochReport> epochs;  // scored on the validation split
  int best_epoch = -1;                     // 1-based
  BopPoseEpochReport best;                 // the selected epoch's validation scores
  metrics::PoseReport best_report;         // and per object
  double seconds_per_step = 0;
};
// Fails (naming `loop.who`) on a non-finite loss, or when no epoch has a finite median validation error.
BopEpochLoopResult run_bop_epochs(const BopEpochLoop& loop, ParameterStore& store, const BopPoseCallbacks& callbacks);

// Writes the test split's outputs to `out_dir`: <model_name>_results.csv and mean_pose_results.csv (BOP results
// files) and report.json (the model's per-object report); returns the message saying so.
std::string write_bop_pose_outputs(const std::string& out_dir, const std::string& model_name,
                                   const std::vector<bop::PoseEstimate>& model_estimates,
                                   const std::vector<bop::PoseEstimate>& mean_pose_estimates,
                                   const metrics::PoseReport& model_report);

// A translation relative to a square image box of centre c and side s px: ((o - c) / s, tz s / (fx d)) for the
// projected centre o and the object's diameter d, so a box's own share of the object fixes it whatever the object's
// size and distance. box_translation_code and translation_from_box_code invert each other.
Eigen::Vector3d box_translation_code(const Eigen::Vector3d& t_m, const Eigen::Matrix3d& K, const Eigen::Vector2d& c,
                                     double s, double diameter_m);
Eigen::Vector3d translation_from_box_code(const Eigen::Vector3d& code, const Eigen::Matrix3d& K,
                                          const Eigen::Vector2d& c, double s, double diameter_m);

// The box prior: each object's mean rotation (chordal) and its mean box translation code placed in the instance's
// own box. It is what a model that is given the box (a crop or a box query) outputs if it ignores the pixels, so a
// model has to beat it, not only the mean-pose baseline (which does not know the box), to show it learned from the
// image.
class BoxPrior {
 public:
  void add(int obj_id, const metrics::Pose& pose, const Eigen::Vector3d& code);
  metrics::Pose predict(int obj_id, const Eigen::Matrix3d& K, const Eigen::Vector2d& c, double s,
                        double diameter_m) const;

 private:
  MeanPoseBaseline rotation_;
  std::map<int, std::pair<Eigen::Vector3d, int>> codes_;
  Eigen::Vector3d all_codes_ = Eigen::Vector3d::Zero();
  int all_ = 0;
};


// An image of a BOP split.
struct BopImageKey {
  int scene_id = 0, im_id = 0;
  auto operator<=>(const BopImageKey&) const = default;
};

// The box the BOP trainers give an instance (bbox_obj, else bbox_visib), or none when the instance is less than
// min_visib_fract visible or has no box.
std::optional<std::array<int, 4>> usable_box(const bop::GtInfo& info, double min_visib_fract);

// The images of `split` with at least one instance that has a usable_box, by scene then image id. Reads the
// scenes' JSON files, no image; `who` names the trainer in errors.
std::vector<BopImageKey> usable_images(const std::string& root, const std::string& split, double min_visib_fract,
                                       const std::string& who);

// Calls visit(scene, key) for each image of `keys` (in order) of `split`, reading each scene's JSON files once
// per run of keys of that scene.
void for_each_image(const std::string& root, const std::string& split, const std::vector<BopImageKey>& keys,
                    const std::function<void(const bop::Scene&, const BopImageKey&)>& visit);

// Where the validation split comes from: these scenes of the training split when given, else chunks of
// consecutive images of each training scene (trainers/common/validation_split.h).
struct BopValidation {
  std::vector<int> scenes;
  ValidationCarve carve;
};

// The held-out protocol's images. Validation: out of the training split (BopValidation), never trained on; the
// trainers select their epoch on it. Test: the test split when it exists under `root` (test_split: then `test` is
// empty, since the test split is listed, like it is read, only for the final evaluation), else 20% of the
// training split in chunks of images, carved out before the validation split.
struct BopSplits {
  std::vector<BopImageKey> train, val, test;
  bool test_split = false;
};
BopSplits split_bop_images(const std::string& root, const std::string& train_split, const std::string& test_split,
                           double min_visib_fract, const BopValidation& validation, const std::string& who);

// Indices 0 .. n-1, a fresh Fisher-Yates shuffle per pass.
class ShuffledOrder {
 public:
  ShuffledOrder(size_t n, uint64_t seed, const std::string& stream);
  size_t next();

 private:
  Rng rng_;
  std::vector<size_t> order_;
  size_t cursor_;
};

bop::PoseEstimate pose_estimate(int scene_id, int im_id, int obj_id, const metrics::Pose& pose);

// Paper-style tables (the PoseLecTr paper's tables 1-2, the STPose paper's table 1) side by side: per object (then mean
// of objects and all instances) the accuracy below 0.1 d of ADD, ADD-S and ADD(-S) for the model (named `model_name`)
// and the baseline, in %.
std::string pose_comparison_table(const metrics::PoseReport& model, const metrics::PoseReport& baseline,
                                  const std::string& model_name);

// Two lines under the table: the box prior's ADD(-S) accuracy, then the model's median ADD(-S), rotation and
// translation errors next to the box prior's.
void print_box_prior_comparison(const std::string& model_name, const BopPoseEpochReport& model,
                                const BopPoseEpochReport& box_prior);

// A split scored once: the model (the selected epoch's weights) next to the mean-pose baseline and the box prior,
// both fitted on the training images.
struct BopPoseSplitScores {
  size_t images = 0, instances = 0;
  BopPoseEpochReport model, mean_pose, box_prior;
  metrics::PoseReport model_report, mean_pose_report;  // per object, for pose_comparison_table
};

// The selected epoch's line on the validation split, then the test split's table and the lines under it, labelled
// "test"; `test_source` says where the test images came from.
void print_validation_and_test(const std::string& model_name, int selected_epoch, const BopPoseSplitScores& validation,
                               const BopPoseSplitScores& test, const std::string& test_source);

// What a BOP pose trainer (train_poselectr, train_stpose) returns beside its model's own figures.
struct BopPoseTrainResult {
  bool test_split = false;                 // the test images are the test split's (else carved out of training)
  std::vector<BopPoseEpochReport> epochs;  // scored on the validation split
  int best_epoch = -1;                     // the least median validation ADD(-S) error: its weights are tested
  // The selected epoch on the validation split, and the test split scored once with its weights; each next to the
  // mean-pose baseline and the box prior, fitted on the training images.
  BopPoseSplitScores validation, test;
  std::vector<bop::PoseEstimate> estimates;  // of the test
  double seconds_per_step = 0, seconds = 0;
  std::vector<float> losses;  // per step
  // Takes the epoch loop's figures.
  void take(BopEpochLoopResult&& loop);
};

// The line a trainer says before training: the validation split's mean-pose baseline and box prior (`box_prior`
// says what the prior puts in the box), ADD(-S) accuracy and median.
std::string validation_baselines_line(const std::string& who, const BopPoseSplitScores& validation,
                                      const std::string& box_prior);

// What `vkpose train poselectr|stpose` prints after training: print_validation_and_test (the test images from
// `test_split` or carved out of the training split), then the steps, the loss and the time.
void print_bop_pose_run(const std::string& model_name, const BopPoseTrainResult& result, const std::string& test_split);

// The figures `vkpose sweep` ranks: val_* of the selected epoch (what a sweep should rank by), test_*, the selected
// epoch and the final loss.
std::map<std::string, double> bop_pose_metrics(const BopPoseTrainResult& result);

// The rotation taking the camera's optical axis (0, 0, 1) to the viewing ray through `pixel` (the smallest such,
// about the axis perpendicular to both). A crop centred on a pixel off the principal point sees the object turned by
// this rotation: an object with one rotation in the camera frame looks different in crops across the image, one
// with one rotation relative to its ray (R_ray^T R, the allocentric rotation) looks the same.
Eigen::Matrix3d ray_rotation(const Eigen::Matrix3d& K, const Eigen::Vector2d& pixel);

// The rotation matrix of a 6D prediction (Gram-Schmidt: x = a1 / |a1|, z = x cross a2 normalized, y = z cross x).
Eigen::Matrix3d rotation_from_6d(const float* r6);

}  // namespace vkp
