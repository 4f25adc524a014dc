#pragma once
// The BOP dataset layout (https://github.com/thodan/bop_toolkit/blob/master/docs/bop_datasets_format.md), read
// unchanged from LINEMOD, LM-O, YCB-V, T-LESS and written identically by the synthetic generators:
//   <dataset>/models/models_info.json, models/obj_000001.ply
//   <dataset>/<split>/<scene 000000>/{scene_gt,scene_camera,scene_gt_info}.json, rgb/ depth/ mask/ mask_visib/
//
// Units: the files are in millimetres; everything in these structs is in METRES (translations, diameters,
// extents, depth images). The conversion happens here, once, in the readers and writers, nowhere else.
// Rotations are row-major 3x3 in the files and Eigen matrices here; cam_R_m2c, cam_t_m2c map model coordinates to
// the OpenCV camera frame (x right, y down, z forward): x_cam = R x_model + t.
// Depth PNGs hold uint16 values d with d * depth_scale = millimetres; read_depth returns metres (0 = no depth).
#include <Eigen/Core>
#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "data/image.h"

namespace vkp::bop {

// models/models_info.json, one entry per object id.
struct ContinuousSymmetry {
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();
};
struct ModelInfo {
  double diameter_m = 0;
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero(), size_m = Eigen::Vector3d::Zero();
  std::vector<Eigen::Matrix4d> symmetries_discrete;  // model-frame transforms; translation column in metres
  std::vector<ContinuousSymmetry> symmetries_continuous;
  bool symmetric() const { return !symmetries_discrete.empty() || !symmetries_continuous.empty(); }
};
using ModelsInfo = std::map<int, ModelInfo>;  // obj_id -> info

// scene_gt.json: the annotated instances of each image, in file order (gt index = position, used by mask names).
struct GtInstance {
  int obj_id = 0;
  Eigen::Matrix3d R_m2c = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_m2c_m = Eigen::Vector3d::Zero();
};
using SceneGt = std::map<int, std::vector<GtInstance>>;  // im_id -> instances

// scene_camera.json.
struct CameraInfo {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  double depth_scale = 1.0;              // depth PNG value * depth_scale = millimetres (kept as in the file)
  std::optional<Eigen::Matrix3d> R_w2c;  // present in some datasets (T-LESS, PBR renderings)
  std::optional<Eigen::Vector3d> t_w2c_m;
};
using SceneCamera = std::map<int, CameraInfo>;  // im_id -> camera

// scene_gt_info.json, one per GtInstance in the same order. Boxes are [x, y, w, h] in pixels (-1s when invisible).
struct GtInfo {
  std::array<int, 4> bbox_obj{-1, -1, -1, -1}, bbox_visib{-1, -1, -1, -1};
  int px_count_all = -1, px_count_valid = -1;  // -1 when the file does not have them (they are optional here)
  int px_count_visib = 0;
  double visib_fract = 0;
};
using SceneGtInfo = std::map<int, std::vector<GtInfo>>;  // im_id -> per-instance info

ModelsInfo read_models_info(const std::string& path);
SceneGt read_scene_gt(const std::string& path);
SceneCamera read_scene_camera(const std::string& path);
SceneGtInfo read_scene_gt_info(const std::string& path);
void write_models_info(const std::string& path, const ModelsInfo& info);
void write_scene_gt(const std::string& path, const SceneGt& gt);
void write_scene_camera(const std::string& path, const SceneCamera& camera);
void write_scene_gt_info(const std::string& path, const SceneGtInfo& info);

// One scene directory: the three JSON files read together and checked against each other (every annotated image
// has a camera; scene_gt_info, when present, has one entry per instance of scene_gt).
struct Scene {
  std::string dir;
  SceneGt gt;  // empty when the scene has no scene_gt.json (a test split without annotations)
  SceneCamera camera;
  SceneGtInfo gt_info;  // empty when the scene has no scene_gt_info.json
};
Scene read_scene(const std::string& scene_dir);
void write_scene(const std::string& scene_dir, const Scene& scene);  // creates the directory; gt_info if not empty

// Paths in the layout ("000007" style names).
std::string scene_dir(const std::string& dataset_root, const std::string& split, int scene_id);
std::string model_path(const std::string& dataset_root, int obj_id);  // models/obj_000001.ply
std::string models_info_path(const std::string& dataset_root);

// Every vertex of models/obj_*.ply as stored, in metres: the points the BOP toolkit's ADD, ADD-S and Proj2D
// average over (inout.load_ply keeps identical vertices, which render/mesh.h's load_mesh joins). data/ply.h.
std::vector<Eigen::Vector3d> read_model_points_m(const std::string& dataset_root, int obj_id);
std::string rgb_path(const std::string& scene_dir, int im_id);  // rgb/000000.png, or .jpg where only that exists
std::string depth_path(const std::string& scene_dir, int im_id);
std::string mask_path(const std::string& scene_dir, int im_id, int gt_index);        // mask/000000_000000.png
std::string mask_visib_path(const std::string& scene_dir, int im_id, int gt_index);  // mask_visib/...

// Images through OpenCV. RGB comes back 3-channel RGB order (grey files are expanded); masks 1-channel 0/255.
data::ImageU8 read_rgb(const std::string& path);
data::ImageF32 read_depth(const std::string& path, double depth_scale);  // metres
data::ImageU8 read_mask(const std::string& path);
// Writers create the parent directory. write_rgb picks PNG or JPEG by the extension; depth values are rounded to
// uint16 units of depth_scale mm (a value beyond 65535 units is an error naming the pixel).
void write_rgb(const std::string& path, const data::ImageU8& rgb);
void write_depth(const std::string& path, const data::ImageF32& depth_m, double depth_scale);
void write_mask(const std::string& path, const data::ImageU8& mask);

// BOP results CSV (the BOP challenge submission format): header "scene_id,im_id,obj_id,score,R,t,time", R nine
// row-major numbers and t three numbers in mm separated by spaces, time in seconds (-1 when unknown). The reader
// takes line 1 as the header only when it contains that text, else as data (the toolkit's load_bop_results);
// blank lines are skipped; a malformed line is an error naming file and line. An empty file has no estimates.
struct PoseEstimate {
  int scene_id = 0, im_id = 0, obj_id = 0;
  double score = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_m = Eigen::Vector3d::Zero();  // metres here, millimetres in the file
  double time_s = -1;
};
void write_results_csv(const std::string& path, const std::vector<PoseEstimate>& estimates);
std::vector<PoseEstimate> read_results_csv(const std::string& path);

}  // namespace vkp::bop
