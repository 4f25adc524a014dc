#pragma once
// `vkpose run`: one evaluation pass of a backbone over an input read from a safetensors file, every stage output
// (and optionally gradients) written to another; the way to compare vkpose with PyTorch on the same weights.
#include <memory>
#include <string>
#include <vector>

#include "models/resnet50.h"
#include "models/vgg19.h"

namespace vkp {

class Device;

struct RunModelOptions {
  std::string model;         // "resnet50" or "vgg19"
  std::string weights_path;  // safetensors state dict; empty: the random initialization (seed 0)
  std::string input_path;    // the tensor "input" (or the file's only tensor), [N, 3, H, W]
  std::string output_path;
  std::string stage;    // the last stage written; empty: the model's last
  std::string grad_of;  // a stage name: also write "grad/input" and "grad/<parameter>" of sum(that output)
  // Training mode, as PyTorch's model.train(): BN normalizes with batch statistics and updates its running
  // statistics (written as "updated/<bn>.running_mean" / ".running_var"), dropout is active.
  bool train = false;
  // resnet50 in eval mode without gradients runs with every BN folded into its conv (fold_resnet50_batch_norm).
  bool fold_batch_norm = true;
  // Sizes beyond what the command line sets (tests use a narrow VGG); stop_after is set from `stage`. A weights
  // file overrides the classifier sizes (resnet50 fc, vgg19 widths and classifier) with its tensors' shapes.
  ResNet50Config resnet50;
  Vgg19Config vgg19;
};

struct RunModelReport {
  std::vector<std::string> written;  // tensor names in the output file, in order
  bool random_init = false;
  size_t weights_ignored = 0;  // file tensors of stages after `stage` (not built)
  bool folded = false;         // BN folded into the convs
};

RunModelReport run_model(const std::shared_ptr<Device>& device, const RunModelOptions& options);

}  // namespace vkp
