#pragma once
// Training and evaluating PoseLecTr (models/poselectr.h) on a BOP-layout dataset.
//
// Input choice: each annotated instance is cropped around its scene_gt_info box (bbox_obj, else bbox_visib; the
// box a detector would give), squared and enlarged by crop_scale, and resized to the model's input size: the
// paper's pipeline takes the object's image region, and a full-image input could not tell which of several objects
// to estimate. Rotation target: R's first two columns (6D, Zhou et al.), R in the camera frame (optionally relative
// to the viewing ray through the crop's centre, allocentric); translation target, relative to the crop
// (so it is predictable from the crop alone): (o - c) / s for the projected centre o, the crop centre c and side s
// in pixels, and tz s / (fx d) for the object's diameter d (the class is known, as from a detector). All nine
// targets are standardized by the training set's mean and spread, so the rotation's entries weigh in the loss as much
// as the translation's; the loss is the MSE of the standardized 6D rotation plus that of the translation code.
//
// Each epoch is scored on validation crops carved out of the training split; early stopping and the selection watch
// their median ADD(-S) error. The selected epoch's weights score the test crops once, at the end (nothing of the
// test split is read before), with data/metrics.h (ADD, ADD-S, ADD(-S) per object, the PoseLecTr paper's tables 1-2)
// next to the mean-pose baseline: every instance gets the mean training pose of its object (chordal mean rotation, mean
// translation), the best a model that ignores the image and its box can do; and next to the box prior (the mean
// rotation and translation code in each crop's own box), what the model gives if it uses the box it is given and
// nothing of the pixels.
#include <Eigen/Core>
#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "data/bop.h"
#include "data/metrics.h"
#include "models/poselectr.h"
#include "trainers/bop_pose/common.h"

namespace vkp {

class Device;
class ParameterStore;
class CompiledStep;
class Optimizer;

// One training or evaluation item: the crop as planar normalized RGB [3, H, W] and its 9 targets (6D rotation,
// then the translation code), each standardized by the training set's mean and spread.
struct PoseLecTrExample {
  std::vector<float> image;
  std::array<float, 9> target{};
};

// A compiled step of the model over a shared ParameterStore: training (forward, backward, Adam) or evaluation.
class PoseLecTrPipeline {
 public:
  PoseLecTrPipeline(std::shared_ptr<Device> device, std::shared_ptr<ParameterStore> store,
                    const PoseLecTrConfig& config, bool training);
  ~PoseLecTrPipeline();
  // Runs one step on config.batch examples (a training step returns the loss, evaluation 0).
  float run(const std::vector<const PoseLecTrExample*>& batch);
  // [batch, 9] predictions of the last run: 6D rotation then translation code, standardized as the targets.
  std::vector<float> predictions() const;
  Optimizer* optimizer() { return optimizer_.get(); }
  void set_lr(double lr);
  const PoseLecTrConfig& config() const { return config_; }
  size_t nodes() const;

 private:
  PoseLecTrConfig config_;
  bool training_;
  std::unique_ptr<Graph> graph_;
  std::unique_ptr<Optimizer> optimizer_;
  std::unique_ptr<CompiledStep> step_;
  Tensor frames_, target_rotation_, target_translation_, loss_, rotation_, translation_;
};

// A square crop box in image pixels.
struct CropBox {
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  double side_px = 0;
};

// A BOP crop with what it takes to turn a prediction back into a pose and score it.
struct PoseLecTrItem {
  PoseLecTrExample example;
  int scene_id = 0, im_id = 0, obj_id = 0;
  metrics::Pose gt;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Vector2d crop_centre_px = Eigen::Vector2d::Zero();
  double crop_side_px = 0;
  double diameter_m = 0;  // the object's (models_info): the translation code's depth is relative to it
  Eigen::Vector3d translation_code = Eigen::Vector3d::Zero();  // before standardization
  std::shared_ptr<const data::ImageU8> rgb;  // the whole image, kept for training items when crops are jittered
  CropBox box() const { return {crop_centre_px, crop_side_px}; }  // the crop's own (unjittered) box
};

// The nine targets of a crop and their inverse. Rotation: the first two columns (6D) of the object's rotation in
// the camera frame, or, when `allocentric`, relative to the viewing ray through the crop's centre (ray_rotation(K,
// centre)^T R: what the crop's pixels show, wherever the crop sits in the image). Translation: the box code of the
// crop (box_translation_code). Each standardized: z = (raw - mean) / std.
struct PoseLecTrTargets {
  bool allocentric = false;
  Eigen::Matrix<double, 9, 1> mean = Eigen::Matrix<double, 9, 1>::Zero();
  Eigen::Matrix<double, 9, 1> std = Eigen::Matrix<double, 9, 1>::Ones();

  // The mean and spread of the items' targets in their own boxes; with crop jitter, of `draws` jittered boxes per
  // item (jittered_box), so that the targets the model is trained on are the ones standardized.
  static PoseLecTrTargets fit(const std::vector<PoseLecTrItem>& items, bool allocentric, double jitter = 0,
                              uint64_t seed = 1, int draws = 8);
  Eigen::Matrix<double, 9, 1> raw(const PoseLecTrItem& item, const CropBox& box) const;
  std::array<float, 9> encode(const PoseLecTrItem& item, const CropBox& box) const;
  // The pose of standardized predictions `z` (9 values) made on the crop `box` of `item`'s image.
  metrics::Pose decode(const float* z, const PoseLecTrItem& item, const CropBox& box) const;
};

// Crop-jitter augmentation: the item's crop box moved by up to `jitter` of its side along each axis and its side
// scaled by a factor in [1 - jitter, 1 + jitter]; jitter = 0 gives the item's own box.
CropBox jittered_box(const PoseLecTrItem& item, double jitter, Rng& rng);
// The crop of a jittered box resampled from the item's whole image (item.rgb), with its targets recomputed for the
// moved box, so they still decode to the item's pose. A model trained on fixed boxes can learn each crop's code by
// heart; one trained on jittered boxes has to read where the object sits in its crop. jitter = 0 returns the item's
// own example.
PoseLecTrExample jittered_example(const PoseLecTrItem& item, double jitter, int size, const PoseLecTrTargets& targets,
                                  Rng& rng);

struct PoseLecTrTrainOptions {
  std::string data;                   // BOP root
  std::string train_split = "train";  // the validation images are carved out of it (`validation`)
  // Scored once, after training, with the selected epoch's weights; absent: 20% of the training images, in chunks.
  std::string test_split = "test";
  BopValidation validation;  // the split early stopping and the epoch's selection watch
  PoseLecTrConfig model = PoseLecTrConfig::demo();
  int max_train_items = 0;  // 0: all
  int max_val_items = 200;  // evenly spread over the validation crops (0: all)
  int max_test_items = 200;
  int steps_per_epoch = 0;  // 0: one pass over the training items
  double crop_scale = 1.2;
  double crop_jitter = 0;  // training crops: jittered_example's `jitter`, drawn afresh for every step
  // The rotation target relative to the crop's viewing ray (PoseLecTrTargets). Off by default: on `synth bop` data,
  // whose rotations are drawn in the camera frame, it trained to lower held-out accuracy (README, BOP table).
  bool allocentric = false;
  double min_visib_fract = 0.1;
  uint64_t seed = 1;
  std::string checkpoint;  // written after the best validation epoch when set
  // When set: poselectr_results.csv (the test estimates) and mean_pose_results.csv (the baseline's), BOP results
  // files that `vkpose eval bop --split <test split>` scores, and report.json of the test.
  std::string out_dir;
};

using PoseLecTrEpochReport = BopPoseEpochReport;

// The validation and test scores sit beside the mean-pose baseline (which does not know the box) and the box prior
// (the object's mean rotation and mean translation code in each crop's own box: what the model gives if it ignores
// the pixels).
struct PoseLecTrTrainResult : BopPoseTrainResult {
  size_t train_items = 0;
};

using PoseLecTrCallbacks = BopPoseCallbacks;

PoseLecTrTrainResult train_poselectr(std::shared_ptr<Device> device, const PoseLecTrTrainOptions& options,
                                     const PoseLecTrCallbacks& callbacks = {});

}  // namespace vkp
