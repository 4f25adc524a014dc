#pragma once
// RMTrack's view of a BOP-layout dataset (data/bop.h): every annotated object instance of every image of the
// chosen scenes is a sample (frame, object, ground-truth pose, K), and every object that occurs gets its mesh
// (models/obj_*.ply, millimetres, as the renderer wants) and model points for ADD(-S). Frames are decoded on use and
// kept while the cache holds them.
#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "data/image.h"
#include "data/metrics.h"
#include "models/rmtrack_geometry.h"
#include "render/renderer.h"

namespace vkp {

struct RmtrackSample {
  int scene_id = 0, im_id = 0, obj_id = 0, gt_index = 0;
  std::string rgb_path;
  std::string depth_path;    // the image's depth PNG (BOP's depth/), which may not exist
  std::string mask_visib_path;  // the instance's visible mask (BOP's mask_visib/), which may not exist
  double depth_scale = 1.0;  // its PNG value * depth_scale = millimetres (scene_camera.json)
  metrics::Pose gt;  // metres
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
};

struct RmtrackObject {
  int obj_id = 0;
  int mesh = 0;  // id in RmtrackDataset::meshes
  double diameter_m = 0;
  bool symmetric = false;                        // models_info symmetries: ADD-S in ADD(-S)
  rmtrack::Symmetries symmetries;                // ... and what they are (the training target's choice)
  std::shared_ptr<metrics::ModelPoints> points;  // every PLY vertex as stored, metres (the held-out metrics)
};

struct RmtrackDatasetOptions {
  std::string root;
  std::string split = "train";
  std::vector<int> scenes;          // empty: every scene directory of the split
  double min_visib_fract = 0.1;     // instances less visible are skipped (when scene_gt_info has the fraction)
  size_t cache_bytes = 512u << 20;  // decoded frames kept in memory
};

class RmtrackDataset {
 public:
  explicit RmtrackDataset(const RmtrackDatasetOptions& options);

  const std::vector<RmtrackSample>& samples() const { return samples_; }
  const RmtrackObject& object(int obj_id) const;  // an Error names the id when the dataset has no such object
  const std::map<int, RmtrackObject>& objects() const { return objects_; }
  const MeshLibrary& meshes() const { return meshes_; }
  int width() const { return width_; }  // of every frame (checked on reading)
  int height() const { return height_; }
  // The frame as planar RGB floats in [0, 1] ([3, H, W]), decoded or from the cache.
  std::shared_ptr<const std::vector<float>> frame(const std::string& rgb_path);
  const std::string& root() const { return options_.root; }

 private:
  RmtrackDatasetOptions options_;
  std::vector<RmtrackSample> samples_;
  std::map<int, RmtrackObject> objects_;
  MeshLibrary meshes_;
  int width_ = 0, height_ = 0;
  std::map<std::string, std::shared_ptr<const std::vector<float>>> cache_;
};

// Scene ids of <root>/<split>/ (directories named by a number), ascending.
std::vector<int> list_scenes(const std::string& root, const std::string& split);

}  // namespace vkp
