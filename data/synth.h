#pragma once
// Synthetic datasets in the real formats (data/bop.h, event_camera.h, cambridge.h), rendered by render/renderer.h
// and written through the data/ writers, so they read back with the data/ readers. Every generator is
// deterministic by its seed (same seed and config, same bytes; the renderer's output is deterministic on one
// device).
//   generate_bop        BOP scenes: random poses, backgrounds, lighting gain/tint, other objects as occluders
//   generate_sequence   BOP scenes of continuous (sinusoidal) trajectories, one object each, for tracking
//   generate_events     Event Camera Dataset sequence: ESIM-style events from renders along a 6-DOF camera path
//   generate_landmarks  Cambridge Landmarks scene: ground + textured buildings seen from camera paths
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "data/event_camera.h"
#include "runtime/random.h"

namespace vkp {
class Device;
}

namespace vkp::synth {

using Progress = std::function<void(const std::string&)>;  // one line per step of a long run; may be empty

struct BopSynthConfig {
  uint64_t seed = 0;
  int width = 640, height = 480;
  // LINEMOD's intrinsics at 640x480, scaled to width x height.
  double fx = 572.4114, fy = 573.57043, cx = 325.2611, cy = 242.04899;
  std::vector<int> obj_ids;  // empty: every object of synth_objects.h
  std::vector<std::string> splits = {"train", "test"};
  int scenes_per_split = 1, images_per_scene = 10;
  int objects_per_image = 3;           // all annotated; the others occlude each one
  int instances_per_object = 1;        // each of those objects this many times (several instances of one object)
  double occlusion_probability = 0.5;  // chance that an object is placed in front of an earlier one
  double z_min_mm = 450, z_max_mm = 1000;
  // 180: rotations uniform over SO(3). Below: R = exp(angle * axis) with a uniformly random axis and the angle uniform
  // in [0, max_rotation_deg], about the model frame as placed facing the camera: a narrower viewpoint range, as the
  // real datasets have (LINEMOD's objects are seen from the upper hemisphere).
  double max_rotation_deg = 180;
  double depth_scale = 0.1;  // PNG units of 0.1 mm (BOP's PBR sets)
  bool surface_pattern = true;  // synth_objects.h: false gives the plain-coloured objects
  Progress progress;
};
// Writes models/, camera.json and <split>/<scene>/ (scene_gt, scene_camera, scene_gt_info, rgb, depth, mask,
// mask_visib) under `out_dir`.
void generate_bop(const std::string& out_dir, const BopSynthConfig& config, std::shared_ptr<Device> device);

struct SequenceSynthConfig {
  uint64_t seed = 0;
  int width = 640, height = 480;
  double fx = 572.4114, fy = 573.57043, cx = 325.2611, cy = 242.04899;
  std::vector<int> obj_ids = {1, 6};
  // Scenes per object: object k's are scenes k n .. k n + n - 1, each on its own trajectory, background and light.
  int scenes_per_object = 1;
  std::string split = "test";
  int frames = 120;
  double fps = 30;
  double z_mm = 700;
  double depth_scale = 0.1;
  bool surface_pattern = true;  // synth_objects.h: false gives the plain-coloured objects
  Progress progress;
};
void generate_sequence(const std::string& out_dir, const SequenceSynthConfig& config, std::shared_ptr<Device> device);

// ESIM (Rebecq et al. 2018): per pixel, L = log(eps + I); an event fires each time L moves by the pixel's
// threshold C from its level at the last event (several per frame interval if it crossed several), with the
// timestamp linearly interpolated between the two frames. C is drawn per pixel and polarity from N(C, sigma_C)
// (fixed-pattern noise, at least min_contrast); noise events arrive at noise_rate_hz per pixel (Poisson, random
// polarity, uniform in time).
struct EventSimConfig {
  double contrast_pos = 0.2, contrast_neg = 0.2, contrast_sigma = 0.03, min_contrast = 0.01;
  double noise_rate_hz = 0;  // per pixel
  double log_eps = 1e-3;
  uint64_t seed = 0;
};
class EventSimulator {
 public:
  EventSimulator(int width, int height, EventSimConfig config);
  // Intensity in [0, 1], row-major width x height. The first frame only sets the reference levels; each later one
  // returns the events in (t_previous, t_s], sorted by time (ties in pixel order).
  std::vector<event_camera::Event> add_frame(double t_s, const std::vector<float>& intensity);
  double contrast(int x, int y, bool positive) const;

 private:
  int width_, height_;
  EventSimConfig config_;
  Rng rng_;
  std::vector<double> reference_, previous_, c_pos_, c_neg_;
  double t_previous_ = 0;
  bool started_ = false;
};

struct EventsSynthConfig {
  uint64_t seed = 0;
  int width = 240, height = 180;  // DAVIS240C
  double fx = 200, fy = 200, cx = 119.5, cy = 89.5;
  double duration_s = 2.0;
  double render_rate_hz = 1000;  // internal frame rate the events are simulated at
  double groundtruth_rate_hz = 200, image_rate_hz = 25, imu_rate_hz = 1000;
  bool objects = true;  // synthetic objects in front of the poster (parallax), else the poster alone
  EventSimConfig sim = {.noise_rate_hz = 0.05};  // seed is taken from `seed`
  Progress progress;
};
void generate_events(const std::string& out_dir, const EventsSynthConfig& config, std::shared_ptr<Device> device);

struct LandmarksSynthConfig {
  uint64_t seed = 0;
  int width = 455, height = 256;  // PoseNet's input before its 224 crop
  double fx = 400, fy = 400;      // cx, cy at the image centre
  int train_sequences = 2, test_sequences = 1, frames_per_sequence = 30;
  int buildings = 10;
  Progress progress;
};
// Writes dataset_train.txt, dataset_test.txt and seqN/frameNNNNN.png under `out_dir`.
void generate_landmarks(const std::string& out_dir, const LandmarksSynthConfig& config, std::shared_ptr<Device> device);

// Rotation from an axis-angle vector (radians), row-major pose helper for the renderer.
Eigen::Matrix3d rotation_from_axis_angle(const Eigen::Vector3d& axis_angle);
std::array<double, 12> render_pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t_mm);

}  // namespace vkp::synth
