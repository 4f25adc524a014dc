#include "trainers/rmtrack/data.h"

#include <algorithm>
#include <cctype>
#include <filesystem>

#include "data/bop.h"
#include "render/mesh.h"
#include "runtime/error.h"

namespace vkp {

namespace fs = std::filesystem;

std::vector<int> list_scenes(const std::string& root, const std::string& split) {
  const fs::path dir = fs::path(root) / split;
  if (!fs::is_directory(dir)) fail("rmtrack: dataset split directory '{}' does not exist", dir.string());
  std::vector<int> ids;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_directory() || name.empty() ||
        !std::all_of(name.begin(), name.end(), [](unsigned char c) { return std::isdigit(c); }))
      continue;
    ids.push_back(std::stoi(name));
  }
  std::sort(ids.begin(), ids.end());
  if (ids.empty()) fail("rmtrack: '{}' holds no scene directories", dir.string());
  return ids;
}

RmtrackDataset::RmtrackDataset(const RmtrackDatasetOptions& o) : options_(o) {
  const bop::ModelsInfo info = bop::read_models_info(bop::models_info_path(o.root));
  const std::vector<int> scenes = o.scenes.empty() ? list_scenes(o.root, o.split) : o.scenes;
  for (int scene_id : scenes) {
    const bop::Scene scene = bop::read_scene(bop::scene_dir(o.root, o.split, scene_id));
    for (const auto& [im_id, instances] : scene.gt) {
      const bop::CameraInfo& camera = scene.camera.at(im_id);  // read_scene checked it exists
      auto gt_info = scene.gt_info.find(im_id);
      for (size_t k = 0; k < instances.size(); ++k) {
        if (gt_info != scene.gt_info.end() && gt_info->second[k].visib_fract < o.min_visib_fract) continue;
        RmtrackSample s;
        s.scene_id = scene_id;
        s.im_id = im_id;
        s.obj_id = instances[k].obj_id;
        s.gt_index = int(k);
        s.rgb_path = bop::rgb_path(scene.dir, im_id);
        s.depth_path = bop::depth_path(scene.dir, im_id);
        s.mask_visib_path = bop::mask_visib_path(scene.dir, im_id, int(k));
        s.depth_scale = camera.depth_scale;
        s.gt.R = instances[k].R_m2c;
        s.gt.t_m = instances[k].t_m2c_m;
        s.K = camera.K;
        samples_.push_back(std::move(s));
      }
    }
  }
  if (samples_.empty())
    fail("rmtrack: no object instances in split '{}' of '{}' (scenes given: {}, min visible fraction {})", o.split,
         o.root, o.scenes.size(), o.min_visib_fract);
  for (const RmtrackSample& s : samples_) {
    if (objects_.count(s.obj_id)) continue;
    auto it = info.find(s.obj_id);
    if (it == info.end())
      fail("rmtrack: object {} (scene {}, image {}) is not in '{}'", s.obj_id, s.scene_id, s.im_id,
           bop::models_info_path(o.root));
    RmtrackObject obj;
    obj.obj_id = s.obj_id;
    obj.diameter_m = it->second.diameter_m;
    obj.symmetric = it->second.symmetric();
    for (const Eigen::Matrix4d& T : it->second.symmetries_discrete)
      obj.symmetries.discrete.push_back({T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>()});
    for (const bop::ContinuousSymmetry& c : it->second.symmetries_continuous)
      obj.symmetries.continuous.push_back({c.axis, c.offset_m});
    Mesh mesh = load_mesh(bop::model_path(o.root, s.obj_id));
    // The held-out ADD(-S) and Proj2D over every PLY vertex as stored, as the BOP toolkit scores them (metrics.h).
    obj.points = std::make_shared<metrics::ModelPoints>(bop::read_model_points_m(o.root, s.obj_id));
    obj.mesh = meshes_.add(std::move(mesh));
    objects_.emplace(s.obj_id, std::move(obj));
  }
  // The frame size, from the first frame (every later one is checked against it).
  const data::ImageU8 first = bop::read_rgb(samples_.front().rgb_path);
  width_ = first.width;
  height_ = first.height;
}

const RmtrackObject& RmtrackDataset::object(int obj_id) const {
  auto it = objects_.find(obj_id);
  if (it == objects_.end()) fail("rmtrack: dataset '{}' has no samples of object {}", options_.root, obj_id);
  return it->second;
}

std::shared_ptr<const std::vector<float>> RmtrackDataset::frame(const std::string& path) {
  auto hit = cache_.find(path);
  if (hit != cache_.end()) return hit->second;
  const data::ImageU8 im = bop::read_rgb(path);
  if (im.width != width_ || im.height != height_)
    fail("rmtrack: frame '{}' is {}x{}, the dataset's frames are {}x{}", path, im.width, im.height, width_, height_);
  const size_t hw = size_t(width_) * size_t(height_);
  auto planar = std::make_shared<std::vector<float>>(3 * hw);
  for (size_t i = 0; i < hw; ++i)
    for (size_t c = 0; c < 3; ++c) (*planar)[c * hw + i] = float(im.pixels[3 * i + c]) * (1.0f / 255.0f);
  if ((cache_.size() + 1) * planar->size() * sizeof(float) <= options_.cache_bytes) cache_.emplace(path, planar);
  return planar;
}

}  // namespace vkp
