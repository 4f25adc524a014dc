#pragma once
// Training of paper 000's event-camera pose transformer (models/event_pose_transformer.h) on one Event Camera
// Dataset sequence: SP-LSTM event images (data/event_image.h), random or novel split, MSE on the pose vector
// (translation standardized per axis; Euler angles in radians or the w >= 0 quaternion), Adam with
// ReduceLROnPlateau on a validation loss (the last 10% of the training list, kept out of training).
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "models/event_pose_transformer.h"
#include "trainers/camera_pose_train.h"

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
  std::vector<CameraPoseLabel> predictions;  // one per `test` index
  int steps_per_epoch = 0, batch = 0;
  size_t train_samples = 0, val_samples = 0;
  double train_seconds = 0;
  int best_epoch = 0;  // the epoch of lowest validation loss, whose weights predict the test set
};

// Euler angles (x, y, z) of R = Rz(z) Ry(y) Rx(x), radians, and back.
Eigen::Vector3d euler_xyz_from_quaternion(const Eigen::Quaterniond& q);
Eigen::Quaterniond quaternion_from_euler_xyz(const Eigen::Vector3d& angles);

EventPoseTrainResult train_event_pose(const std::shared_ptr<Device>& device, const EventPoseTransformerConfig& config,
                                      const EventPoseSamples& samples, const std::vector<size_t>& train,
                                      const std::vector<size_t>& test,
                                      const std::function<void(const EventPoseEpoch&)>& progress = {});

}  // namespace vkp
