#pragma once
// Training and evaluating STPose (models/stpose.h) on a BOP-layout dataset.
//
// Input: the full image resized to the model's input size (aspect not kept: boxes are normalized to the image, so the
// queries see the same stretch), one object query per annotated instance (at most config.queries per image; the
// rest of the queries padded and masked). Query boxes (cx, cy, w, h of bbox_obj, else bbox_visib) come from the
// ground truth (PoET's "gt" mode), the ground truth with a uniform jitter of the centre and size (training only), or
// a detector file. Targets are the instance's R and t in metres; the loss is PoET's, summed over decoder layers:
// translation = mean Euclidean distance, rotation = mean geodesic angle (docs/formulas.md) over the real queries.
// With the box-code translation (STPoseTranslation::BoxCode) the translation target is the code in the query's
// box (the jittered box when training on jittered boxes) and its distance is taken in standardized units.
// Each epoch is scored on a validation split carved out of the training images (last decoder layer, data/metrics.h);
// the epoch of least median ADD(-S) error is selected, and its weights score the test split once, at the end, next
// to the mean-pose baseline and the box prior (trainers/bop_pose/common.h). Nothing of the test split is read
// before then.
#include <Eigen/Core>
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "models/stpose.h"
#include "trainers/bop_pose/common.h"

namespace vkp {

class Device;
class ParameterStore;
class CompiledStep;
class Optimizer;

struct STPoseInstance {
  int obj_id = 0, class_index = 0;
  double diameter_m = 0;  // the object's (the box code's scale)
  metrics::Pose gt;
  std::array<double, 4> box_px{};  // x, y, w, h
};

// One image: the resized planar ImageNet-normalized input and its instances.
struct STPoseImage {
  int scene_id = 0, im_id = 0;
  int width_px = 0, height_px = 0;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  std::vector<float> image;
  std::vector<STPoseInstance> instances;
};

// What a step uploads for one image: query boxes normalized to the image.
struct STPoseQueries {
  const STPoseImage* image = nullptr;
  std::vector<std::array<float, 4>> boxes;  // cx, cy, w, h in [0, 1], one per instance (first config.queries)
};

// The square a query box's code is taken in: the box's centre and its larger side, in pixels of the image.
struct QuerySquare {
  Eigen::Vector2d centre_px;
  double side_px = 0;
};
QuerySquare query_square(const std::array<float, 4>& box, const STPoseImage& image);

// The translation target of an instance under its query box (normalized cx, cy, w, h), before standardization:
// t in metres, or under BoxCode its box_translation_code in the query's square. stpose_translation_from_target
// inverts it.
Eigen::Vector3d stpose_translation_target(STPoseTranslation kind, const STPoseImage& image,
                                          const STPoseInstance& instance, const std::array<float, 4>& box);
Eigen::Vector3d stpose_translation_from_target(STPoseTranslation kind, const Eigen::Vector3d& target,
                                               const STPoseImage& image, const STPoseInstance& instance,
                                               const std::array<float, 4>& box);

// A compiled step over a shared ParameterStore: training (forward, backward, AdamW with clipping) or evaluation.
class STPosePipeline {
 public:
  STPosePipeline(std::shared_ptr<Device> device, std::shared_ptr<ParameterStore> store, const STPoseConfig& config,
                 bool training);
  ~STPosePipeline();
  float run(const std::vector<STPoseQueries>& batch);  // config.batch images; the loss when training
  // Last run's poses of the last decoder layer, [batch][query], translations in metres (box codes decoded in the
  // last run's query boxes; padded queries keep the raw output).
  std::vector<std::vector<metrics::Pose>> poses() const;
  size_t nodes() const;
  const STPoseOutputs& outputs() const { return outputs_; }
  Optimizer* optimizer() { return optimizer_.get(); }

 private:
  STPoseConfig config_;
  bool training_;
  std::unique_ptr<Graph> graph_;
  std::unique_ptr<Optimizer> optimizer_;
  std::unique_ptr<CompiledStep> step_;
  STPoseInputs inputs_;
  STPoseOutputs outputs_;
  std::vector<STPoseQueries> last_batch_;
  Tensor target_t_, target_R_, weight_, loss_;
};

enum class STPoseBoxSource { GroundTruth, Jittered, Detector };
const char* stpose_box_source_name(STPoseBoxSource s);  // "gt", "jitter", "detector"

struct STPoseTrainOptions {
  std::string data;                   // BOP root
  std::string train_split = "train";  // the validation images are carved out of it (`validation`)
  // Scored once, after training, with the selected epoch's weights; absent: 20% of the training images, in chunks.
  std::string test_split = "test";
  BopValidation validation;  // the split the epoch is selected on
  STPoseConfig model = STPoseConfig::demo();
  int max_train_images = 0;  // 0: all
  int max_val_images = 100;  // evenly spread over the validation images (0: all)
  int max_test_images = 100;
  int steps_per_epoch = 0;  // 0: one pass over the training images
  double min_visib_fract = 0.1;
  STPoseBoxSource boxes = STPoseBoxSource::GroundTruth;
  double jitter = 0.1;  // Jittered: centre and size moved by up to this fraction of the box's size
  // Detector: a CSV of scene_id,im_id,obj_id,x,y,w,h[,score] (pixels; a header line is skipped), the
  // highest-scoring box of an object in a test image taken as its query (training and validation use the ground
  // truth: the file's ids are the test split's).
  std::string detector_boxes;
  uint64_t seed = 1;
  std::string out_dir;  // stpose_results.csv, mean_pose_results.csv, report.json of the test (for `vkpose eval bop`)
};

struct STPoseTrainResult : BopPoseTrainResult {
  size_t train_images = 0;
  int64_t tokens = 0, kept_tokens = 0;
};

STPoseTrainResult train_stpose(std::shared_ptr<Device> device, const STPoseTrainOptions& options,
                               const BopPoseCallbacks& callbacks = {});

}  // namespace vkp
