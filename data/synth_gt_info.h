#pragma once
// scene_gt_info.json entries from rendered masks, shared by the synthetic generators (synth_bop.cpp) and the
// labeler's output (label/label_output.cpp).
#include <Eigen/Core>
#include <array>

#include "data/bop.h"
#include "render/mesh.h"

namespace vkp {
struct CameraIntrinsics;
}

namespace vkp::synth {

// Unclipped 2-D box of the projected vertices, as BOP's bbox_obj (which renders into an enlarged canvas).
std::array<int, 4> projected_box(const Mesh& mesh_mm, const Eigen::Matrix3d& R, const Eigen::Vector3d& t_mm,
                                 const CameraIntrinsics& k);
// Boxes and pixel counts of one instance from its full mask and its visible mask (0/255).
bop::GtInfo gt_info_of(const data::ImageU8& mask_all, const data::ImageU8& mask_visib,
                       const std::array<int, 4>& bbox_obj);

}  // namespace vkp::synth
