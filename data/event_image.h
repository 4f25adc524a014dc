#pragma once
// Event images and the train/test splits of the event-camera pose paper (sec. 4.1), which follows SP-LSTM (Nguyen et
// al. 2019):
// - one image per ground-truth pose k from every event with t_{k-1} < t <= t_k (the first image takes every event
//   up to t_0; events after the last pose are unused);
// - background 0.5 grey; a pixel where events fell holds the polarity of the latest one (1 brighter, 0 darker);
// - resized from the sensor to the network input (224x224 by default) and replicated to 3 channels, in [0, 1];
// - label [px, py, pz, qx, qy, qz, qw] of pose k, quaternion normalised.
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "data/event_camera.h"
#include "data/image.h"

namespace vkp::data {

struct EventImageConfig {
  int sensor_width = 240, sensor_height = 180;  // DAVIS240C
  int out_width = 224, out_height = 224, out_channels = 3;
  // Linear blends neighbouring pixels (values between 0, 0.5 and 1); Nearest keeps the three levels.
  enum class Resize { Linear, Nearest, Area } resize = Resize::Linear;
};

struct EventImageSample {
  size_t index = 0;  // of the ground-truth pose
  double t_s = 0;
  std::array<float, 7> label{};
  size_t event_count = 0;  // events that fell in the window
  ImageF32 image;          // out_height x out_width x out_channels
};

// The sensor-resolution event image of `events` (in time order), before resizing: one channel.
ImageF32 event_image(const std::vector<event_camera::Event>& events, const EventImageConfig& config);
// Resizes a one-channel sensor image to the network input of `config`, replicating channels.
ImageF32 resize_event_image(const ImageF32& sensor_image, const EventImageConfig& config);

// Streams events.txt once and calls `on_image` per ground-truth pose, in order; memory holds one image. An event
// outside the sensor is an error naming the file and line. Returns the number of images.
size_t for_each_event_image(const std::string& events_path, const std::vector<event_camera::StampedPose>& groundtruth,
                            const EventImageConfig& config,
                            const std::function<void(const EventImageSample&)>& on_image);

// Sample indices, each list ascending. train gets round(train_fraction * n) samples.
struct Split {
  std::vector<size_t> train, test;
};
Split random_split(size_t n, uint64_t seed, double train_fraction = 0.7);  // seeded Fisher-Yates shuffle
Split novel_split(size_t n, double train_fraction = 0.7);                  // first part train, the rest test

}  // namespace vkp::data
