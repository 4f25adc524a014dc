#pragma once
// Training of the event-camera pose paper's event-camera pose transformer (models/event_pose_transformer.h) on one
// Event Camera Dataset sequence: SP-LSTM event images (data/event_image.h), random or novel split, MSE on the pose
// vector (translation standardized per axis; Euler angles in radians or the w >= 0 quaternion), Adam with
// ReduceLROnPlateau on a validation loss. The validation samples are chunks of consecutive samples (in time) of the
// training list, kept out of training (trainers/common/validation_split.h); the epoch of least validation loss is
// selected and its weights predict the test samples, once, after training.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "models/event_pose_transformer.h"
#include "trainers/common/validation_split.h"
#include "trainers/relocalization/camera_pose.h"

namespace vkp {

class Device;

struct EventPoseSamples {
  int size = 0;                        // square image side
  std::vector<uint8_t> images;         // one channel per image (the three are copies), value * 255
  std::vector<CameraPoseLabel> labels;
  std::vector<double> t_s;
};

// Every event image of the sequence directory at size x size.
EventPoseSamples load_event_pose_samples(const std::string& sequence_dir, int size);

struct EventPoseEpoch {
  int epoch = 0;
  double train_loss = 0, val_loss = 0, lr = 0, seconds = 0;
};

struct EventPoseTrainResult {
  std::vector<EventPoseEpoch> epochs;
  std::vector<size_t> train, val;                // the sample indices trained on and validated on
  std::vector<CameraPoseLabel> val_predictions;  // one per `val` index, with the selected epoch's weights
  std::vector<CameraPoseLabel> predictions;      // one per `test` index, the same weights
  int steps_per_epoch = 0, batch = 0;
  size_t train_samples = 0, val_samples = 0;
  double train_seconds = 0;
  int best_epoch = 0;  // the epoch of lowest validation loss, whose weights predict the test set
};

// Euler angles (x, y, z) of R = Rz(z) Ry(y) Rx(x), radians, and back.
Eigen::Vector3d euler_xyz_from_quaternion(const Eigen::Quaterniond& q);
Eigen::Quaterniond quaternion_from_euler_xyz(const Eigen::Vector3d& angles);

// `train` and `test` index `samples` (in time order); `validation` is carved out of `train` by sample index.
EventPoseTrainResult train_event_pose(const std::shared_ptr<Device>& device, const EventPoseTransformerConfig& config,
                                      const EventPoseSamples& samples, const std::vector<size_t>& train,
                                      const std::vector<size_t>& test,
                                      const std::function<void(const EventPoseEpoch&)>& progress = {},
                                      const ValidationCarve& validation = {});

}  // namespace vkp
