#pragma once
// A pose from the auxiliary flow head instead of the pose head (an option of the tracker; the paper regresses the
// pose). The rendering at the source pose gives each object pixel its model point (the renderer's xyz); the flow
// head says where each 8 x 8 patch's object pixels went in the frame. Each patch with enough object pixels is one
// 2-D/3-D correspondence: the mean model point of its object pixels, and their mean pixel moved by the predicted
// flow. The pose is the least-squares reprojection fit to them (OpenCV's iterative PnP, Levenberg-Marquardt),
// started at the source pose, in the crop's pixel frame (K' of crop_intrinsics, models/rmtrack_geometry.h).
#include <array>
#include <vector>

#include "models/rmtrack_geometry.h"

namespace vkp::rmtrack {

struct FlowPoseOptions {
  double min_patch_coverage = 0.25;  // patches with fewer object pixels than this share are left out
  int min_patches = 6;               // fewer usable patches: keep the source pose
};

struct FlowPoseResult {
  Pose pose;
  int patches = 0;       // correspondences used
  bool solved = false;   // false: too few patches or the solver failed; pose is the source then
};

// flow [2, s, s] in patches (the head's output, kFlowScale pixels per unit), xyz [3, S, S] in mm and mask
// [S, S] of the rendering at `source`, S = 8 s; crop_k = fx', fy', cx', cy' of the crop.
FlowPoseResult pose_from_flow(const Pose& source, const std::array<double, 4>& crop_k, const std::vector<float>& flow,
                              const std::vector<float>& xyz_mm, const std::vector<float>& mask, int side,
                              const FlowPoseOptions& options = {});

// How a refinement iteration turns the network's outputs into the next pose. Regression: the pose head's relative
// pose applied to the source (the paper's). Flow: the PnP fit's rotation and the object's image position (the
// direction of t) with the pose head's depth, as depth from the scale of 8-pixel patches is poorly conditioned.
// FlowPnp: all of the fit. An unsolved fit leaves the pose head's pose.
enum class PoseSolver { Regression, Flow, FlowPnp };
const char* pose_solver_name(PoseSolver solver);  // regression | flow | flow-pnp
Pose solved_pose(PoseSolver solver, const Pose& regressed, const FlowPoseResult& fit);

}  // namespace vkp::rmtrack
