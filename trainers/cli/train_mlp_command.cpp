// `vkpose train mlp`: the foundation's example job on synthetic data.
#include <CLI/CLI.hpp>

#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/distributed.h"
#include "trainers/cli/distributed_options.h"
#include "trainers/cli/option_checks.h"
#include "trainers/tools/mlp_example.h"
#include "trainers/tools/sweep.h"

namespace vkp::cli {

void register_train_mlp(CLI::App& train) {
  auto* cmd = train.add_subcommand("mlp", "Train an MLP on synthetic teacher-network data (captured, replayed step)");
  static MlpConfig config;
  static std::string device_selector, metrics;
  cmd->add_option("--steps", config.steps, "Training steps")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--batch", config.batch, "Batch size (under mpirun the global batch, split among the ranks)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--hidden", config.hidden, "Hidden width")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--layers", config.hidden_layers, "Hidden layers")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--samples", config.samples, "Synthetic samples")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--lr", config.lr, "Adam learning rate")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", config.seed, "Seed for data, initialization and order")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--profile", config.profile, "Timestamp every node and print a per-op time table");
  cmd->add_option("--device", device_selector, "Device index or name substring");
  cmd->add_option("--metrics", metrics, "Write the final figures here as JSON (what `vkpose sweep` ranks)")
      ->check(output_file());
  cmd->add_option("--checkpoint", config.checkpoint, "Write a checkpoint (safetensors) here after the last step")
      ->check(output_file());
  cmd->add_option("--checkpoint-every", config.checkpoint_every, "Also write the checkpoint every N steps")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--resume", config.resume, "Continue from this checkpoint up to --steps in total");
  add_distributed_options(*cmd);
  cmd->callback([] {
    auto device = Device::open({.selector = device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    print_data_parallel(config.batch);
    fmt::print("mlp: {} inputs, {} x {} hidden (ReLU), {} outputs, batch {}, {} steps, Adam lr {}\n", config.inputs,
               config.hidden_layers, config.hidden, config.outputs, config.batch, config.steps, config.lr);
    if (!config.resume.empty()) fmt::print("resuming from {}\n", config.resume);
    MlpResult r = train_mlp(device, config, [](int step, float loss, double rate) {
      fmt::print("step {:>6}  loss {:.6f}  {:.1f} steps/s\n", step, loss, rate);
      std::fflush(stdout);
    });
    double first = r.losses.front(), last = r.losses.back();
    fmt::print("recorded step: {} dispatches, {} barriers, temporaries {:.1f} KiB planned ({:.1f} KiB without reuse)\n",
               r.nodes, r.barriers, r.arena_bytes / 1024.0, r.unplanned_bytes / 1024.0);
    // A resumed run's first loss is that of the step after the checkpoint.
    std::string first_name = r.first_step ? fmt::format("step {}", r.first_step + 1) : "initial";
    fmt::print("loss: {} {:.6f}, final {:.6f} ({:.2f}% of {})\n", first_name, first, last, 100.0 * last / first,
               first_name);
    if (!config.checkpoint.empty()) fmt::print("checkpoint: {} (step {})\n", config.checkpoint, config.steps);
    fmt::print("time per step: {:.3f} ms wall (upload, submit, wait, read loss)", r.wall_ms_per_step);
    if (config.profile)
      fmt::print(", {:.3f} ms on the device (timestamps), {:.3f} ms host overhead\n\n{}", r.device_ms_per_step,
                 r.wall_ms_per_step - r.device_ms_per_step, r.profile_table);
    fmt::print("\n");
    if (!metrics.empty() && World::get().root())
      write_run_metrics(metrics, {{"final_loss", last}, {"first_loss", first}, {"ms_per_step", r.wall_ms_per_step}});
  });
}

}  // namespace vkp::cli
