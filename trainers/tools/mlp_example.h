#pragma once
// The foundation's example: an MLP learns a fixed random "teacher" network from synthetic data, trained by a
// captured step (forward, backward, Adam) recorded once and replayed.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace vkp {

class Device;

struct MlpConfig {
  int inputs = 16;
  int hidden = 64;
  int hidden_layers = 2;
  int outputs = 4;
  int batch = 64;        // the global batch: under mpirun each rank takes batch / ranks of it
  int samples = 2048;   // synthetic training set size
  int steps = 1500;
  float lr = 3e-3f;
  uint64_t seed = 1;
  bool profile = false;  // timestamp every node of the step
  // Under mpirun, train data-parallel with the other ranks (false: this process trains alone, a reference run).
  bool data_parallel = true;

  // Checkpoints. With `steps` and `profile` these are not part of the config a resumed run must match.
  std::string checkpoint;    // when set: written every `checkpoint_every` steps and after the last one
  int checkpoint_every = 0;  // 0: only after the last step
  std::string resume;        // a checkpoint to continue from; `steps` stays the total, counted from step 0
};

// The fields that define a run (model, data, optimizer) as JSON: the config checkpoints store and compare.
std::string mlp_config_json(const MlpConfig& config);

struct MlpResult {
  int first_step = 0;             // the step of losses[0]: the checkpoint's step when resuming, else 0
  std::vector<float> losses;      // one per step trained (data-parallel: the mean over the ranks)
  double wall_ms_per_step = 0;    // host view: upload, submit, wait, read back the loss
  double device_ms_per_step = 0;  // from timestamps, when profiling
  size_t nodes = 0, barriers = 0;
  uint64_t arena_bytes = 0, unplanned_bytes = 0;
  std::string profile_table;
  std::vector<float> final_parameters;  // ParameterStore::snapshot() after the last step
};

// `progress(step, loss, steps_per_second)` is called every few steps when given.
MlpResult train_mlp(std::shared_ptr<Device> device, const MlpConfig& config,
                    const std::function<void(int, float, double)>& progress = {});

}  // namespace vkp
