#pragma once
// The automatic labeling of the STPose paper's section 3.4: from an RGB-D sequence whose first frame's object poses are
// known, recover the camera trajectory (features + RANSAC + ICP odometry, loop closures, pose graph, bundle
// adjustment) and write every frame's object poses, in the BOP layout. Also scores each stage against a full
// ground truth where one is given. OpenCV and Ceres stay inside label/*.cpp.
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "data/bop.h"
#include "label/bundle_adjustment.h"
#include "label/features.h"
#include "label/icp.h"
#include "label/matching.h"
#include "label/pose_graph.h"

namespace vkp {
class Device;
}

namespace vkp::label {

struct LabelOptions {
  std::string scene_dir;         // rgb/, depth/, scene_camera.json
  std::string first_frame_path;  // scene_gt.json layout holding the first frame's objects
  std::string out_dir;           // scene_gt.json, scene_gt_info.json, scene_camera.json, mask/, mask_visib/
  std::string models_dir;        // obj_XXXXXX.ply (mm), for masks and ADD; empty: <scene_dir>/../../models
  std::string gt_path;           // optional full scene_gt.json: scores every stage
  bool masks = true;
  int keyframe_stride = 10;                                    // frames kept for loop closure
  int loop_check_stride = 5;                                   // every this many frames looks for loop closures
  int loop_min_gap = 30;                                       // frames between the two ends of a loop closure
  int max_loops_per_check = 3;                                 // nearest keyframes tried
  double loop_max_distance_m = 0.35, loop_max_angle_deg = 35;  // candidates by the current trajectory estimate
  int min_loop_inliers = 30;
  // Edge information for the pose graph and the bundle adjustment's priors: ICP's Hessian rescaled to the
  // sigmas of PoseEdge (edge_information_from_icp), or those sigmas alone (isotropic).
  bool icp_edge_information = true;
  FeatureOptions features;
  RansacOptions ransac;
  IcpOptions icp;
  BundleOptions bundle;
  std::function<void(const std::string&)> progress;
};

struct StagePoses {
  std::string name;
  std::vector<Eigen::Isometry3d> world_from_frame;  // world = the first frame's camera
  double seconds = 0;
};

// Errors of one stage against the ground truth (over every frame and labelled object).
struct StageErrors {
  std::string name;
  double trajectory_mean_mm = 0, trajectory_max_mm = 0, trajectory_mean_deg = 0, trajectory_max_deg = 0;
  double label_add_mean_mm = 0, label_add_max_mm = 0, label_rotation_mean_deg = 0, label_rotation_max_deg = 0;
  // Per frame: the camera pose error gt^-1 * estimate (translation in the frame's camera axes, metres; angle).
  std::vector<Eigen::Vector3d> frame_translation_error_m;
  std::vector<double> frame_rotation_error_deg;
};

struct LabelReport {
  std::vector<int> im_ids;             // the frames, in order
  std::vector<int> icp_only_frames;    // no feature fit: odometry by ICP alone (im_ids)
  std::vector<int> few_marker_frames;  // no marker seen (im_ids)
  std::vector<PoseEdge> edges;         // odometry (frame indices) and loop closures
  int loop_closures = 0;
  std::vector<StagePoses> stages;   // odometry, + pose graph, + bundle adjustment
  std::vector<StageErrors> errors;  // per stage, when a ground truth was given
  BundleReport bundle;
  double seconds_front_end = 0, seconds_output = 0, seconds_total = 0;
};

// Runs the pipeline and writes the outputs of the last stage. A frame the odometry cannot link to the one before
// (no depth, no overlap) breaks the chain: the frames before it are still labelled and written, then an Error
// names the scene, the frame and the reason.
LabelReport label_sequence(const LabelOptions& options, std::shared_ptr<Device> device);

// The object poses of every frame: camera trajectory composed with the first frame's labels.
// x_cam_i = camera_i_from_world * world_from_model, world_from_model = the first frame's x_cam_0 = R x + t.
bop::SceneGt propagate_labels(const std::vector<bop::GtInstance>& first, const std::vector<int>& im_ids,
                              const std::vector<Eigen::Isometry3d>& world_from_frame);

// The --help table and the `vkpose label` summary: one row per stage.
std::string format_stage_table(const std::vector<StageErrors>& errors);

}  // namespace vkp::label
