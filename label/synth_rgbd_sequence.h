#pragma once
// Synthetic RGB-D sequences for the automatic labeler: objects of synth_objects.h standing on a table printed
// with ArUco markers over a cluttered texture, seen along a smooth hand-held-like camera path (a to-and-fro arc
// around the table with wobble, so the camera revisits its first views: loop closures), with depth noise.
// Written in the BOP layout under `out_dir`:
//   models/ (obj_XXXXXX.ply, models_info.json)
//   <split>/000000/rgb/, depth/, scene_camera.json, scene_gt.json (every frame: the ground truth for scoring)
//   <split>/000000/scene_gt_0.json (frame 0 only: the labels `vkpose label` starts from)
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace vkp {
class Device;
}

namespace vkp::label {

struct RgbdSequenceConfig {
  uint64_t seed = 0;
  int width = 640, height = 480;
  double fx = 572.4114, fy = 573.57043, cx = 325.2611, cy = 242.04899;  // LINEMOD's, scaled to the size
  std::vector<int> obj_ids = {1, 2, 6};
  std::string split = "test";
  int frames = 300;
  double fps = 30;
  double orbit_radius_mm = 650, camera_height_mm = 520;
  double arc_deg = 50;                // the camera swings +-arc_deg around the table and back (one period per sequence)
  double depth_noise_mm_at_1m = 1.0;  // Gaussian, growing with the square of the depth
  double depth_scale = 0.1;           // depth PNG unit in mm
  std::function<void(const std::string&)> progress;
};

void generate_rgbd_sequence(const std::string& out_dir, const RgbdSequenceConfig& config,
                            std::shared_ptr<Device> device);

// The scene directory the generator writes (<out_dir>/<split>/000000).
std::string rgbd_sequence_scene_dir(const std::string& out_dir, const RgbdSequenceConfig& config);

}  // namespace vkp::label
