#pragma once
// RMTrack training (the RMTrack paper, section 4.3: "randomly generates a rendered image with small translation and
// rotation for each frame of real image, so the rendered image will never be exhausted"): each step draws a batch
// of (frame, object, ground truth) samples from a BOP-layout dataset and a fresh DeepIM perturbation per sample on
// the host (one seeded RNG), and replays one recorded step that renders at the perturbed poses, crops the frames,
// runs the network, the loss on the relative-pose label, backward and Adam (trainers/rmtrack/pipeline.h).
// Validation: ADD(-S) accuracy (< 0.1 diameter) of one refinement iteration from perturbed ground truth on held-out
// frames, next to the same score of the perturbed poses themselves.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "models/rmtrack.h"
#include "models/rmtrack_flow_pose.h"
#include "models/rmtrack_geometry.h"
#include "models/rmtrack_loss.h"
#include "trainers/common/validation_split.h"

namespace vkp {

class Device;

struct RmtrackTrainConfig {
  std::string dataset;  // BOP layout root
  std::string split = "train";
  std::vector<int> scenes;  // empty: all scenes of the split
  // Held out for validation, never drawn for training: these whole scenes of val_split when given (of the training
  // split, they leave the training scenes), else chunks of consecutive images of the training scenes
  // (trainers/common/validation_split.h: neighbouring frames of a sequence are near duplicates, so every n-th image
  // would validate on frames whose neighbours train). val_carve.fraction 0 without val_scenes: no validation.
  std::string val_split;  // empty: the training split
  std::vector<int> val_scenes;
  ValidationCarve val_carve;
  int val_frames = 64;  // at most this many held-out samples per validation, evenly spread
  int val_every = 200;  // steps between validations (0: only after the last step)
  double min_visib_fract = 0.1;

  RmtrackConfig model = RmtrackConfig::demo();
  int batch = 8;
  int steps = 2000;
  double lr = 1e-4;
  // Per step: linear warm-up from lr / warmup_steps over the first warmup_steps, then (cosine) half a cosine from
  // lr down to 1% of it at the last step, or (constant) lr throughout.
  enum class LrSchedule { Cosine, Constant } lr_schedule = LrSchedule::Cosine;
  int warmup_steps = 100;
  rmtrack::Perturbation perturbation;
  RmtrackLoss loss = RmtrackLoss::Label;  // label MSE (the paper's), DeepIM's point matching, or both
  int loss_points = 64;                   // model points per object of the point-matching loss
  double crop_scale = 1.4;
  // For objects with symmetries (models_info), train towards the symmetric equivalent of the ground truth closest
  // in rotation to the perturbed pose (rmtrack::closest_symmetric_pose): the images show nothing of a rotation
  // about a symmetry axis. false: the ground truth as annotated (the paper says nothing on symmetries).
  bool symmetric_target = true;
  // DeepIM's auxiliary flow loss (models/rmtrack_loss.h) at this weight; > 0 also gives the model its flow head
  // (model.flow_head). 0: none, the paper's setting.
  double flow_loss_weight = 0.0;
  // A self-supervised render-and-compare term at this weight (RmtrackPipelineOptions::render_loss_weight; not in
  // the paper). 0: none.
  double render_loss_weight = 0.0;
  // The share of samples whose frame is made inside the step (RmtrackSyntheticFrame, trainers/rmtrack/pipeline.h):
  // the sample's object at a uniformly random rotation (its translation kept), lit by a random gain (0.7-1.3)
  // and tint (0.88-1.12) per channel, over a random window of the sample's frame of the crop's size. 0: only
  // the dataset's frames (the paper's setting).
  double synthetic_fraction = 0.0;
  uint64_t seed = 1;
  bool profile = false;
  // Written after the first step: one PNG per batch item, the frame crop next to the rendering (what the network
  // sees), for checking data and geometry by eye. Empty: none.
  std::string dump_inputs_dir;
  // Every training step's network inputs and labels appended to this file, for training another implementation on
  // exactly the same stream (scripts/rmtrack_torch_reference.py). Per step: the frame crops [B, 3, S, S] and the
  // renderings [B, 3, S, S] as float32, then per item 6 float32, the label (rotation vector, translation change /
  // tz, translation_output_scale not applied). Little-endian. Empty: none.
  std::string export_samples;

  std::string checkpoint;  // written every checkpoint_every steps (0: only after the last) and at the end
  int checkpoint_every = 0;
  std::string resume;  // continue from this checkpoint; `steps` stays the total
};

// The fields a resumed run must match (model, data selection, optimizer, perturbation) as JSON. Also what the
// tracker reads back from a checkpoint: "model" (rmtrack_config_json) and "crop_scale".
std::string rmtrack_train_config_json(const RmtrackTrainConfig& config);

// The learning rate of 0-based step `step` under config's schedule.
double rmtrack_learning_rate(const RmtrackTrainConfig& config, int step);

struct RmtrackValidation {
  int step = 0;
  size_t frames = 0;
  double accuracy_initial = 0, accuracy_refined = 0;  // fraction with ADD(-S) < 0.1 diameter
  double mean_add_initial_m = 0, mean_add_refined_m = 0;
  // Where the error is: mean rotation angle to the ground truth (deg; symmetric objects included as they are)
  // and translation distance (m), before and after the iteration.
  double mean_rotation_initial_deg = 0, mean_rotation_refined_deg = 0;
  double mean_translation_initial_m = 0, mean_translation_refined_m = 0;
  // With the flow head: the same iteration with the pose from a flow solver (models/rmtrack_flow_pose.h) in place
  // of the pose head's, for Flow and FlowPnp.
  struct SolverScore {
    rmtrack::PoseSolver solver = rmtrack::PoseSolver::Flow;
    double accuracy = 0, mean_add_m = 0, mean_rotation_deg = 0, mean_translation_m = 0;
    size_t unsolved = 0;
  };
  std::vector<SolverScore> flow_solvers;
};

struct RmtrackTrainResult {
  int first_step = 0;
  std::vector<float> losses;
  // With flow_loss_weight > 0: the flow loss of each step (before its weight), and the mean over the steps of
  // what predicting no flow would score.
  std::vector<float> flow_losses;
  double zero_flow_loss = 0;
  // The loss of predicting "no change" (a zero label) on the same batches, under the same loss: the level a model
  // must get below. Its mean over the steps, and each step's (beside `losses`).
  double zero_prediction_loss = 0;
  std::vector<float> zero_prediction_losses;
  std::vector<RmtrackValidation> validations;
  size_t train_samples = 0, val_samples = 0;
  double wall_ms_per_step = 0;    // host view, validation and checkpoints excluded
  double device_ms_per_step = 0;  // with profile
  size_t nodes = 0, barriers = 0;
  std::string profile_table;
};

struct RmtrackTrainCallbacks {
  std::function<void(int step, float loss, double steps_per_second)> progress;  // about once a second
  std::function<void(const RmtrackValidation&)> validation;
};

RmtrackTrainResult train_rmtrack(std::shared_ptr<Device> device, const RmtrackTrainConfig& config,
                                 const RmtrackTrainCallbacks& callbacks = {});

}  // namespace vkp
