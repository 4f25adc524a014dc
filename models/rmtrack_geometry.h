#pragma once
// RMTrack's pose geometry on the host (the RMTrack paper, sections 3.1 and 3.3; docs/papers.md):
// the relative-pose label the network regresses, its inverse, the view-field-corrected crop window, and the
// DeepIM-style training perturbation. Poses map model -> OpenCV camera (x = R p + t), translations in metres.
//
// Label convention (6 numbers): r = rotation vector (axis * angle, radians) of R_delta = R_tgt R_src^T in the
// camera frame, and (t_tgt - t_src) / tz_src. Applying it: R_new = exp(r) R_src, t_new = t_src + tz_src * label_t.
#include <Eigen/Core>
#include <array>
#include <vector>

#include "data/metrics.h"
#include "runtime/random.h"

namespace vkp::rmtrack {

using Pose = metrics::Pose;
using Label = std::array<double, 6>;

Eigen::Matrix3d rotation_from_vector(const Eigen::Vector3d& r);  // Rodrigues
Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& R);       // its inverse, angle in [0, pi]

Label relative_pose_label(const Pose& src, const Pose& tgt);
Pose apply_pose_label(const Pose& src, const Label& label);

// The crop window (x0, y0, width, height in image pixels, render()'s convention: the window starts at the
// left/top edge of pixel (x0, y0)) around an object at translation t, of diameter `diameter_m`:
//   centre   x = fx tx / tz + cx,  y = fy ty / tz + cy                       eqs. 5-6 (K's principal point for X/2)
//   side     s = crop_scale * f * diameter / |t|   (the object's size at the image centre at the same distance)
//   stretch  width = s_x (tx^2 + tz^2) / tz^2,  height = s_y (ty^2 + tz^2) / tz^2                   eqs. 7-8
// so the window widens towards the image borders as the pinhole projection stretches the object there (with the
// |t| base, eq. 7 is exact for a small object on the image's horizontal axis, eq. 8 on the vertical one).
struct ViewFieldWindow {
  double x0 = 0, y0 = 0, width = 0, height = 0;
};
ViewFieldWindow view_field_crop(const Eigen::Vector3d& t_m, const Eigen::Matrix3d& K, double diameter_m,
                                double crop_scale);
// fx', fy', cx', cy' of the window rendered as a side x side crop, in the renderer's convention
// (shaders/render/setup.comp): fx' = fx side / width, cx' = (cx - x0 + 0.5) side / width - 0.5, likewise in y.
std::array<double, 4> crop_intrinsics(const Eigen::Matrix3d& K, const ViewFieldWindow& window, int side);

// DeepIM's training perturbation (docs/formulas.md): rotation by Euler angles each N(0, rotation_deg) about the camera
// axes (R_src = Rz Ry Rx R_gt), translation + N(0, xy_m) in x and y and N(0, z_m) in z. The perturbed depth is
// kept at least min_z_fraction of the true one (a pose behind the camera cannot be rendered).
struct Perturbation {
  double rotation_deg = 15.0;
  double xy_m = 0.01;
  double z_m = 0.05;
  double min_z_fraction = 0.5;
};
Pose perturb_pose(const Pose& gt, const Perturbation& p, Rng& rng);

// An object's symmetries as BOP's models_info gives them (model frame, metres): discrete transforms T (the model
// looks the same under p -> R_T p + t_T) and continuous rotations about an axis through an offset point.
struct Symmetries {
  struct Continuous {
    Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
    Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();
  };
  std::vector<Pose> discrete;  // the identity is implied
  std::vector<Continuous> continuous;
  bool empty() const { return discrete.empty() && continuous.empty(); }
};

// Of the poses that look like `gt` under the object's symmetries (gt composed with a symmetry: R_gt R_T,
// R_gt t_T + t_gt), the one whose rotation is closest to `source`'s. For each discrete symmetry (and the identity)
// the angle about the first continuous axis is solved in closed form: with M = R_src^T R_gt R_T, maximise
// trace(M R_a(th)) = A cos th + B sin th + a^T M a, A = trace M - a^T M a, B = trace(M [a]x), so th = atan2(B, A).
// A render-and-compare network sees only the symmetric appearance, so this is the change it can predict: training
// towards gt itself would ask it for a rotation about the symmetry axis that nothing in the images shows.
Pose closest_symmetric_pose(const Pose& gt, const Pose& source, const Symmetries& symmetries);

}  // namespace vkp::rmtrack
