#pragma once
// RMTrack's training losses on the predicted relative pose (models/rmtrack_geometry.h has the label convention).
//   Label:         MSE between the network's output and the scaled label (rotation vector, translation / tz
//                  * translation_output_scale), the paper's regression target.
//   PointMatching: DeepIM's point-matching loss (docs/formulas.md): the mean squared distance between the
//                  object's model points moved by the predicted pose and by the ground truth, in units of the
//                  object's diameter.
//                  It weighs rotation and translation by how far they move the object's surface, where the label
//                  MSE weighs a radian of rotation like a tenth of tz of translation whatever the object's size.
//   Both:          their sum.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "models/rmtrack_geometry.h"
#include "runtime/graph.h"

namespace vkp {

struct Mesh;

enum class RmtrackLoss { Label, PointMatching, Both };
RmtrackLoss parse_rmtrack_loss(const std::string& name);  // label | point-matching | both
const char* rmtrack_loss_name(RmtrackLoss loss);

// R(r) q for rotation vectors r [B, 1, 3] and points q [B, P, 3], by Rodrigues' formula
//   R q = q + a (r x q) + b (r (r . q) - |r|^2 q),  a = sin t / t,  b = (1 - cos t) / t^2,  t = |r|,
// with a and b as their Taylor series in t^2 up to t^14 (truncation error below 1e-9 for t <= 2 rad), smooth at
// t = 0, and built from elementwise ops only (no sin / cos kernel needed).
Tensor rotate_points_by_vector(Tensor r, Tensor q);

// The graph inputs of the point-matching loss of a batch, all in units of each object's diameter d:
//   source_points [B, P, 3]: R_src p / d for the model points p; source_translation [B, 1, 3]: t_src / d;
//   source_depth [B, 1, 1]: tz_src / d; target_points [B, P, 3]: (R_gt p + t_gt) / d.
struct PointMatchingInputs {
  Tensor source_points, source_translation, source_depth, target_points;
};

// prediction [B, 6] (rotation vector, translation label * translation_output_scale) applied to the source pose
// (R = exp(r) R_src, t = t_src + tz_src * label_t), then the mean over points and axes of the squared distance
// to the target points.
Tensor point_matching_loss(Tensor prediction, const PointMatchingInputs& inputs, double translation_output_scale);

// The predicted pose as the renderer's [B, 3, 4] (R | t, mm): prediction [B, 6] applied to source_poses_mm
// [B, 3, 4] as above (R = exp(r) R_src, t = t_src + tz_src * label_t), differentiable in the prediction.
Tensor predicted_pose_mm(Tensor prediction, Tensor source_poses_mm, double translation_output_scale);

// DeepIM's auxiliary flow loss. The rendering at the source pose carries each object pixel's model point X (the
// renderer's xyz, mm); the ground truth moves it to K_crop (R_tgt X + t_tgt), so its flow is that projection minus
// the pixel. Per patch of 8 x 8 crop pixels, the target is the mean flow over the patch's object pixels divided by
// kFlowScale, and the loss is the mean over patches, weighted by the share of object pixels in each, of the squared
// error summed over x and y.
struct FlowInputs {
  Tensor rotation;     // [B, 3, 3] R_tgt
  Tensor translation;  // [B, 3, 1] t_tgt, mm
  Tensor focal;        // [B, 2, 1] the crop's fx', fy' (renderer convention: K adjusted to the window)
  Tensor centre;       // [B, 2, 1] the crop's cx', cy'
};
constexpr double kFlowScale = 8.0;  // one patch
// The flow target [B, 2, S/8, S/8] and its weights [B, 1, S/8, S/8] from xyz [B, 3, S, S] and mask [B, 1, S, S].
struct FlowTarget {
  Tensor flow, weight;
};
FlowTarget flow_target(const FlowInputs& inputs, Tensor xyz_mm, Tensor mask);
Tensor flow_loss(Tensor predicted_flow, const FlowTarget& target);

// `count` vertices spread evenly over the mesh's vertex list, in metres (meshes are in mm): the loss's points.
std::vector<Eigen::Vector3d> sample_model_points(const Mesh& mesh, int count);

// The same loss on the host, float64, for one item: points p (metres, model frame) and diameter_m.
double point_matching_error(const rmtrack::Pose& source, const rmtrack::Label& label, const rmtrack::Pose& target,
                            const std::vector<Eigen::Vector3d>& points_m, double diameter_m);

}  // namespace vkp
