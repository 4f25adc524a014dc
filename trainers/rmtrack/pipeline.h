#pragma once
// One RMTrack step as a compiled graph, shared by training, validation, tracking and the benchmark: the renderer
// draws each item's object at its source (previous or perturbed) pose directly as the S x S crop of the
// view-field window (models/rmtrack_geometry.h), crop_resize cuts the frame at the same window, the two are
// stacked to [B, 6, S, S] and the network predicts the relative pose. Training steps add the loss (MSE against
// the scaled label), backward and Adam, all in the same recorded command buffer; the host only uploads the
// frames, poses, windows and labels of each run.
#include <Eigen/Core>
#include <array>
#include <memory>
#include <optional>
#include <vector>

#include "layers/optimizers.h"
#include "models/rmtrack.h"
#include "models/rmtrack_flow_pose.h"
#include "models/rmtrack_geometry.h"
#include "models/rmtrack_loss.h"
#include "render/renderer.h"
#include "runtime/step.h"

namespace vkp {

struct RmtrackPipelineOptions {
  int batch = 8;
  int frame_width = 640, frame_height = 480;
  bool training = false;      // loss, backward and the optimizer; BatchNorm in training mode
  OptimizerConfig optimizer;  // training only (Adam by default)
  double crop_scale = 1.4;    // window side = crop_scale * projected diameter (models/rmtrack_geometry.h)
  bool profile = false;       // timestamps per node
  RmtrackLoss loss = RmtrackLoss::Label;  // training only (models/rmtrack_loss.h)
  // Training only: items may carry a synthetic frame (RmtrackItem::synthetic), rendered inside the step.
  bool synthetic_frames = false;
  int loss_points = 64;                   // model points per object of the point-matching loss
  // Training only: weight of DeepIM's auxiliary flow loss (models/rmtrack_loss.h); needs the model's flow_head.
  // 0: none, the paper's.
  double flow_loss_weight = 0;
  // Training only: weight of a self-supervised render-and-compare term (not in the paper): the predicted pose
  // rendered through the differentiable renderer and compared with the frame crop (render/render_compare.h).
  // 0: none.
  double render_loss_weight = 0;
};

// A frame made inside the step: the object rendered at the item's target pose into the same window as the
// rendering (so it is the crop directly), lit by a gain per channel, over the crop of the item's frame at
// background_window (x0, y0, width, height in frame pixels). Unlimited target poses: the network cannot learn a
// sequence's poses by heart, only to compare the two images.
struct RmtrackSyntheticFrame {
  std::array<double, 4> background_window{};
  std::array<double, 3> light{1, 1, 1};
};

struct RmtrackItem {
  int mesh = 0;
  rmtrack::Pose source;  // the pose rendered (previous estimate, or the perturbed ground truth)
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  double diameter_m = 0;
  std::shared_ptr<const std::vector<float>> frame;  // planar [3, H, W] in [0, 1]; null: keep the last upload
  std::optional<rmtrack::Pose> target;              // training: the ground truth the label points to
  std::optional<RmtrackSyntheticFrame> synthetic;   // training with synthetic_frames: the frame crop is made
};

class RmtrackPipeline {
 public:
  RmtrackPipeline(std::shared_ptr<Device> device, std::shared_ptr<ParameterStore> store, const MeshLibrary& meshes,
                  const RmtrackConfig& model, const RmtrackPipelineOptions& options);
  ~RmtrackPipeline();

  // Uploads a batch (exactly `batch` items) and replays the step. Returns the loss (training) or 0.
  float run(const std::vector<RmtrackItem>& items);
  // The training loss a prediction of "no change" (all zeros) would score on these items, computed on the host:
  // the level the network must get below.
  double zero_prediction_loss(const std::vector<RmtrackItem>& items) const;
  // The labels the network predicted in the last run, decoded (translation_output_scale undone).
  std::vector<rmtrack::Label> predictions() const;
  // The poses after applying them to the items' sources.
  std::vector<rmtrack::Pose> refined(const std::vector<RmtrackItem>& items) const;
  // Inference with the model's flow head: the last run's flow fitted by PnP per item (models/rmtrack_flow_pose.h).
  std::vector<rmtrack::FlowPoseResult> flow_fits(const std::vector<RmtrackItem>& items) const;

  Graph& graph() { return *graph_; }
  CompiledStep& step() { return *step_; }
  Optimizer* optimizer() { return optimizer_.get(); }
  const RmtrackPipelineOptions& options() const { return options_; }
  const RmtrackConfig& model_config() const { return model_config_; }
  // The last training run's auxiliary flow loss (before its weight), and what predicting no flow would have
  // scored on the same targets; 0 without the flow loss.
  float flow_loss() const;
  // With render_loss_weight > 0: the last step's render-and-compare loss (before its weight); else 0.
  float render_loss() const;
  float zero_flow_loss() const;
  // The last run's network inputs, [B, 3, S, S] each (retained: step().read() them).
  Tensor rendered() const { return rendered_; }
  Tensor frame_crop() const { return frame_crop_; }

 private:
  RmtrackPipelineOptions options_;
  RmtrackConfig model_config_;
  rmtrack::ViewFieldWindow window(const RmtrackItem& item) const;  // the item's crop, around its source pose

  std::unique_ptr<Graph> graph_;
  std::unique_ptr<Rmtrack> model_;
  std::unique_ptr<Optimizer> optimizer_;
  std::unique_ptr<CompiledStep> step_;
  Tensor frames_, mesh_ids_, poses_, intrinsics_, crops_, labels_, prediction_, loss_, rendered_, frame_crop_;
  Tensor target_poses_, background_windows_, light_, synthetic_select_;  // synthetic frames
  PointMatchingInputs point_matching_;
  FlowInputs flow_inputs_;
  Tensor render_loss_;
  Tensor flow_loss_, zero_flow_loss_, predicted_flow_, rendered_xyz_, rendered_mask_;
  std::vector<std::vector<Eigen::Vector3d>> model_points_m_;  // per mesh id, for the point-matching loss
  std::vector<float> frame_data_;
};

}  // namespace vkp
