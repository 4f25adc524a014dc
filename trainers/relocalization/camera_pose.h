#pragma once
// Training of the camera-pose CNN paper's camera-pose regressors (models/camera_pose_cnn.h) from VGG19 fc7 features,
// plus the relocalisation scoring both camera-pose trainers print: held-out median errors next to those of predicting
// the training set's mean pose.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "models/camera_pose_cnn.h"
#include "trainers/common/validation_split.h"

namespace vkp {

class Device;
class ParameterStore;

struct CameraPoseLabel {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
};

// An image file as VGG19 takes it: resized to size x size, RGB, ImageNet mean / std normalized, [3, size, size].
std::vector<float> load_vgg_image(const std::string& path, int size);

struct VggFinetuneEpoch {
  int epoch = 0;
  double loss = 0;     // mean MSE over the epoch's steps (the 7 normalized targets)
  double seconds = 0;  // since fine-tuning started
};

// VGG19's parameters as the fc7 features use them: `vgg_weights` (a torchvision vgg19 state dict as safetensors;
// classifier.6 may be there and is ignored) or, without them, random initialization from config.seed; then, with
// config.vgg_finetune.epochs > 0, trained with a linear pose head on the training images' poses (the head is left
// in the store, "pose_head.*", and unused by the features). `progress` after each fine-tuning epoch.
std::shared_ptr<ParameterStore> prepare_vgg19(const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& config,
                                              const std::vector<std::string>& train_image_paths,
                                              const std::vector<CameraPoseLabel>& train_labels,
                                              const std::string& vgg_weights,
                                              const std::function<void(const VggFinetuneEpoch&)>& progress = {});

// VGG19 (eval mode) fc7 features of every image, [images, fc7 width] row-major, with the parameters of `vgg`
// (prepare_vgg19). `progress(done, total)` after each batch.
std::vector<float> extract_vgg19_fc7(const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& config,
                                     const std::shared_ptr<ParameterStore>& vgg,
                                     const std::vector<std::string>& image_paths,
                                     const std::function<void(size_t, size_t)>& progress = {});

struct CameraPoseEpoch {
  int epoch = 0;
  double rotation_loss = 0, translation_loss = 0;  // mean MSE over the epoch's steps (normalized targets)
  // The same MSEs of the validation features (eval mode: no dropout); NaN without a validation split.
  double val_rotation_loss = 0, val_translation_loss = 0;
  double seconds = 0;  // since training started
};

// A validation split (carved out of the training images, never trained on): rows of features and their poses.
struct CameraPoseValidation {
  std::vector<float> features;
  std::vector<CameraPoseLabel> labels;
};

struct CameraPoseTrainResult {
  LsaProjection lsa;
  Eigen::Vector3d translation_mean = Eigen::Vector3d::Zero(), translation_std = Eigen::Vector3d::Ones();
  std::vector<CameraPoseEpoch> epochs;
  std::vector<CameraPoseLabel> val_predictions;  // of the validation features, after the last epoch
  std::vector<CameraPoseLabel> predictions;      // of the test features, quaternions normalized
  double lsa_seconds = 0, train_seconds = 0;
  int batch = 0, steps_per_epoch = 0;
};

// Fits the LSA on `train_features` ([n, dim]), trains both regressors (translations standardized per axis,
// quaternions on the hemisphere of the training set's mean rotation) for config.epochs (the paper's fixed schedule:
// no epoch is selected), scoring the validation features after each epoch; then asks for the test features, once,
// and predicts a pose for each of their rows. Writes the model (LSA, target statistics, both regressors'
// parameters, config in the metadata) to `model_path` if given, with `feature_extractor`'s parameters under
// "vgg19." when given (a fine-tuned VGG19: the model's features cannot be computed without it).
CameraPoseTrainResult train_camera_pose(const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& config,
                                        const std::vector<float>& train_features, int64_t dim,
                                        const std::vector<CameraPoseLabel>& train_labels,
                                        const CameraPoseValidation& validation,
                                        const std::function<std::vector<float>()>& test_features,
                                        const std::string& model_path = "",
                                        const std::function<void(const CameraPoseEpoch&)>& progress = {},
                                        const ParameterStore* feature_extractor = nullptr);
// The same without a validation split, predicting `predict_features`.
CameraPoseTrainResult train_camera_pose(const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& config,
                                        const std::vector<float>& train_features, int64_t dim,
                                        const std::vector<CameraPoseLabel>& train_labels,
                                        const std::vector<float>& predict_features, const std::string& model_path = "",
                                        const std::function<void(const CameraPoseEpoch&)>& progress = {},
                                        const ParameterStore* feature_extractor = nullptr);

// Translation (m) and rotation 2 acos(|<q, q^>|) (degrees) errors.
struct RelocalizationErrors {
  std::vector<double> translation_m, rotation_deg;
  double median_translation_m() const;
  double median_rotation_deg() const;
  double mean_translation_m() const;
  double mean_rotation_deg() const;
  double rmse_translation_m() const;  // sqrt(mean of squared errors): the camera-pose CNN paper's table 1
  double rmse_rotation_deg() const;
};
RelocalizationErrors relocalization_errors(const std::vector<CameraPoseLabel>& truth,
                                           const std::vector<CameraPoseLabel>& predicted);
// Mean position, and the rotation maximizing sum <q, q_i>^2 (largest eigenvector of sum q_i q_i^T, Markley 2007).
CameraPoseLabel mean_pose(const std::vector<CameraPoseLabel>& labels);

// A relocalization trainer's table of one split (`split`: "validation", "test"): `model_name`'s median / mean errors
// next to predicting the mean training pose for every image. Returns the same figures as the metrics `vkpose
// sweep` ranks, named `prefix` + figure ("val_", "test_").
std::map<std::string, double> report_relocalization(const std::string& split, const std::string& model_name,
                                                    const std::vector<CameraPoseLabel>& truth,
                                                    const std::vector<CameraPoseLabel>& predicted,
                                                    const std::vector<CameraPoseLabel>& train_labels,
                                                    const std::string& prefix);

// The validation frames of a list of training images: chunks of consecutive images of each sequence (the directory
// of the image's path, "seq1/frame00001.png"), in list order (trainers/common/validation_split.h).
std::vector<bool> carve_image_sequences(const std::vector<std::string>& image_paths, const ValidationCarve& carve);

}  // namespace vkp
