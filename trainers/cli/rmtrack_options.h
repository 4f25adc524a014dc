#pragma once
// The command-line options of an RMTrack training run (model size, schedule, perturbation, ...), shared by
// `vkpose train rmtrack` and `vkpose eval rmtrack --leave-one-out`, which trains one model per held-out object.
#include <cstdint>
#include <string>
#include <vector>

#include "trainers/rmtrack/train.h"

namespace CLI {
class App;
}

namespace vkp::cli {

struct RmtrackTrainOptions {
  RmtrackTrainConfig config;
  std::string preset = "demo";
  int64_t depth = 0, width = 0, input_size = 0;
  std::vector<int64_t> stem_kernels;  // empty: the preset's
  int64_t correlation = 0;            // RmtrackConfig::correlation_displacement
  std::string pose_head = "cls";      // cls | patches (RmtrackConfig::pose_from_patches)
  // config.model from the preset and the overrides; call once the command line is parsed.
  void resolve_model();
};

// --model, --depth, --width, --input-size, --stem-kernels, --batch, --steps, --lr, --lr-schedule, --warmup-steps, the
// perturbation,
// --crop-scale, --min-visib and --seed.
void add_rmtrack_train_options(CLI::App& cmd, RmtrackTrainOptions& options);
// One line each for the model and the perturbation of a run about to start.
void print_rmtrack_train_setup(const RmtrackTrainConfig& config);

}  // namespace vkp::cli
