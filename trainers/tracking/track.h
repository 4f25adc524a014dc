#pragma once
// RMTrack tracking (the RMTrack paper, section 4.4): a trained checkpoint run over one BOP scene as a continuous
// sequence. The first frame starts from ground truth plus noise (as the paper does for LINEMOD); every frame renders at
// the previous estimate, crops, predicts the relative pose and applies it, `iterations` times, then optionally aligns
// the rendering to the frame by optical flow (`align_steps`). Shared by `vkpose track` and `vkpose eval rmtrack`.
#include <memory>
#include <string>
#include <vector>

#include "data/bop.h"
#include "models/rmtrack.h"
#include "models/rmtrack_flow_pose.h"
#include "models/rmtrack_geometry.h"
#include "trainers/tracking/gradient_align.h"
#include "trainers/tracking/render_align.h"

namespace vkp {

class Device;
class RmtrackDataset;

// The model and crop scale a `vkpose train rmtrack` checkpoint was trained with (its "config" metadata).
struct RmtrackCheckpointConfig {
  RmtrackConfig model;
  double crop_scale = 1.4;
};
RmtrackCheckpointConfig read_rmtrack_checkpoint_config(const std::string& path);

struct RmtrackTrackOptions {
  int iterations = 2;
  rmtrack::Perturbation init_noise{5.0, 0.005, 0.01, 0.5};  // DeepIM-style sigmas of the first frame's pose
  uint64_t seed = 0;
  std::string overlays_dir;  // one PNG per frame (the estimate's contour on the frame); empty: none
  // Regression: the pose head (the paper's); Flow, FlowPnp: PnP on the flow head's per-patch flow
  // (rmtrack::PoseSolver, models/rmtrack_flow_pose.h; checkpoints trained with the flow loss).
  using Solver = rmtrack::PoseSolver;
  Solver solver = Solver::Regression;
  // After the network's iterations, this many steps of render-and-compare alignment by dense optical flow
  // (trainers/tracking/render_align.h; not in the paper). 0: none. With iterations = 0 the network is not run at all.
  int align_steps = 0;
  RenderAlignOptions align;
  // How the alignment steps align: Flow as above, or RenderGradient: align_steps Adam iterations through the
  // differentiable renderer (trainers/tracking/gradient_align.h), for objects without texture to follow.
  enum class AlignBy { Flow, RenderGradient };
  AlignBy align_by = AlignBy::Flow;
  GradientAlignOptions gradient_align;
  int frame_step = 1;  // track every this many frames (a faster motion between the frames tracked)
};

struct RmtrackTrackResult {
  int scene_id = 0, obj_id = 0;
  double diameter_m = 0;
  rmtrack::Pose initial;                 // the first frame's noisy start, also the held-fixed baseline
  std::vector<bop::PoseEstimate> poses;  // one per frame, in im_id order
  // Per frame: ADD(-S) (ADD-S for symmetric objects) and Proj2D of the tracked estimate and of the initial pose
  // held fixed, the baseline a tracker must beat.
  std::vector<double> error_m, error_fixed_m, proj2d_px, proj2d_fixed_px;
  double seconds = 0;   // upload + render + crop + network + alignment, all frames
  size_t rejected = 0;  // refinements that put the object behind the camera (the previous estimate was kept)
  size_t unsolved = 0;  // flow solvers: iterations with too few patches or no PnP solution (the pose head's pose used)
  size_t align_unsolved = 0;  // frames whose last alignment step found too few points or no fit

  // Fraction of frames with ADD(-S) below `fraction` of the diameter (tracked or held fixed).
  double accuracy(double fraction, bool fixed = false) const;
  double proj2d_accuracy(double px, bool fixed = false) const;
  double mean_error_m(bool fixed = false) const;
};

// Tracks object `obj_id` (0: the first annotated one) through the frames of `data`, which must hold exactly one
// scene (RmtrackDatasetOptions::scenes).
RmtrackTrackResult track_rmtrack(std::shared_ptr<Device> device, const std::string& weights, RmtrackDataset& data,
                                 int obj_id, const RmtrackTrackOptions& options);

}  // namespace vkp
