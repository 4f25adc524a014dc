// `vkpose run MODEL`: a backbone's stage outputs (and gradients) for an input, safetensors in and out.
#include <CLI/CLI.hpp>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/tools/run_model.h"

namespace vkp::cli {

void register_run(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "Run resnet50 or vgg19 on an input tensor; write every stage output");
  static RunModelOptions options;
  static std::string device_selector;
  cmd->add_option("model", options.model, "resnet50 or vgg19")->required()->check(CLI::IsMember({"resnet50", "vgg19"}));
  cmd->add_option("--weights", options.weights_path,
                  "State dict (safetensors, torchvision names); default: random init");
  cmd->add_option("--input", options.input_path, "Safetensors file with the tensor 'input' [N, 3, H, W]")->required();
  cmd->add_option("--output", options.output_path, "Safetensors file to write the outputs to")->required();
  cmd->add_option("--stage", options.stage, "Last stage to build and write (default: logits)");
  cmd->add_option("--grad-of", options.grad_of, "Also write gradients of sum(this output): grad/input, grad/<param>");
  cmd->add_flag("--train", options.train,
                "Training mode as PyTorch's model.train(): BN uses batch statistics (the updated running statistics "
                "are written as updated/<bn>.running_*), dropout is active");
  cmd->add_flag("!--no-fold", options.fold_batch_norm,
                "resnet50: keep BN separate in eval mode (default: folded into the convs when no gradient is asked)");
  cmd->add_option("--device", device_selector, "Device index or name substring");
  cmd->callback([] {
    auto device = Device::open({.selector = device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    if (options.weights_path.empty()) fmt::print("weights: none given, using the random initialization (seed 0)\n");
    RunModelReport report = run_model(device, options);
    if (report.weights_ignored)
      fmt::print("weights: {} tensors of stages after '{}' ignored\n", report.weights_ignored, options.stage);
    fmt::print("mode: {}\n", options.train   ? "train (batch statistics)"
                             : report.folded ? "eval, BN folded into the convs"
                                             : "eval");
    fmt::print("wrote {} tensors to {}:", report.written.size(), options.output_path);
    for (const auto& name : report.written)
      if (!name.starts_with("grad/") && !name.starts_with("updated/")) fmt::print(" {}", name);
    fmt::print("{}{}\n", options.grad_of.empty() ? "" : " and their gradients (grad/...)",
               options.train ? ", updated running statistics (updated/...)" : "");
  });
}

}  // namespace vkp::cli
