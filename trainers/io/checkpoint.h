#pragma once
// Weights and training checkpoints as safetensors files.
//
// Weights: one F32 tensor per parameter, named as in the ParameterStore ("mlp.hidden0.weight"), the layout of
// a PyTorch state_dict saved with safetensors.torch.save_file.
//
// Checkpoints: one file holding everything a run needs to continue bit for bit:
//   "param/<parameter>"          every parameter's values
//   "state/<buffer>/<parameter>" every optimizer state buffer of the store ("adam.exp_avg"), per parameter, so a
//                                checkpoint does not depend on the store's layout (alignment, declaration order)
//   metadata                     format version, step, epoch, optimizer kind, steps t and learning rates, the
//                                trainer's config (JSON) and whatever else it passes in (RNG states) as strings
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "runtime/tensor.h"
#include "trainers/io/safetensors.h"

namespace vkp {

class ParameterStore;
class Optimizer;

struct LoadOptions {
  // Every parameter of the store must be in the file with its shape, and nothing else; otherwise an Error lists
  // every problem and nothing is loaded. Non-strict: loads what matches, reports the rest.
  bool strict = true;
  // File tensor names are prefix + parameter name; file tensors without the prefix are ignored (a submodule's
  // parameters out of a whole model's file, as torch's load_state_dict(strict=False) with a prefix).
  std::string prefix;
};

struct LoadReport {
  struct Mismatch {
    std::string name;
    Shape expected;  // the store's
    Shape found;     // the file's
  };
  // Parameter names, the prefix removed.
  std::vector<std::string> loaded;
  std::vector<std::string> missing;     // in the store, not in the file
  std::vector<std::string> unexpected;  // in the file, not in the store
  std::vector<Mismatch> mismatched;     // in both, different shapes: not loaded

  bool complete() const { return missing.empty() && unexpected.empty() && mismatched.empty(); }
  // "missing: a, b; unexpected: c; shape mismatch: d (store [2, 3], file [3, 2])"
  std::string problems() const;
};

// Writes the file's matching tensors into the store, which must be materialized (values converted to float).
LoadReport load_parameters(ParameterStore& store, const SafeTensorsFile& file, const LoadOptions& options = {});
void save_parameters(const ParameterStore& store, const std::string& path,
                     const std::map<std::string, std::string>& metadata = {});

struct CheckpointInfo {
  uint64_t step = 0;                         // training steps done
  uint64_t epoch = 0;                        // the trainer's meaning (epochs started, completed, ...)
  std::string config_json;                   // the trainer's config; resuming compares it
  std::map<std::string, std::string> extra;  // RNG states, data cursors: whatever the trainer needs back
};

// `optimizer` may be null (no optimizer state is saved then, only the store's parameters).
void save_checkpoint(const std::string& path, const ParameterStore& store, const Optimizer* optimizer,
                     const CheckpointInfo& info);
// Restores parameters, and with an optimizer its state buffers, steps and learning rates; the optimizer must be
// of the checkpoint's kind and already appended (it zeroes its state when built). Everything is checked before
// anything is written. A non-empty `expected_config_json` is compared with the checkpoint's config first:
// an Error names every differing field.
CheckpointInfo load_checkpoint(const std::string& path, ParameterStore& store, Optimizer* optimizer,
                               const std::string& expected_config_json = "");

// Throws an Error naming every field (dotted path) in which two JSON configs differ, with both values.
void check_same_config(const std::string& path, const std::string& saved_json, const std::string& current_json);

}  // namespace vkp
