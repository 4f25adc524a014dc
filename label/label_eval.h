#pragma once
// Scoring a labeling against a full ground truth: the camera trajectory relative to the first frame (the ground
// truth one comes from the first object's poses: camera_0_from_camera_i = m2c_0 * m2c_i^-1) and each propagated
// object pose (ADD in mm, rotation error in degrees, data/metrics.h).
#include <map>
#include <string>
#include <vector>

#include "data/bop.h"
#include "label/labeler.h"

namespace vkp::label {

using ModelPoints = std::map<int, std::vector<Eigen::Vector3d>>;  // obj_id -> model points (metres)

// Vertices of models_dir/obj_XXXXXX.ply, every n-th so at most max_points per object.
ModelPoints load_model_points(const std::string& models_dir, const std::vector<int>& obj_ids, size_t max_points = 2000);

// `labels` and `gt` by im_id; frames of `im_ids` missing from `gt` are an error naming the frame.
StageErrors score_stage(const std::string& name, const std::vector<int>& im_ids,
                        const std::vector<Eigen::Isometry3d>& world_from_frame, const bop::SceneGt& labels,
                        const bop::SceneGt& gt, const ModelPoints& models);

}  // namespace vkp::label
