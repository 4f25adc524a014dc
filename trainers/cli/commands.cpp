#include "trainers/cli/commands.h"

#include <CLI/CLI.hpp>

#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"

namespace vkp::cli {

void register_devices(CLI::App& app);
void register_bench(CLI::App& app);
void register_train_mlp(CLI::App& train);
void register_train_poselectr(CLI::App& train);
void register_train_stpose(CLI::App& train);
void register_train_camera_pose(CLI::App& train);
void register_train_event_pose(CLI::App& train);
void register_train_rmtrack(CLI::App& train);
void register_track(CLI::App& app);
void register_fit_colours(CLI::App& app);
void register_run(CLI::App& app);
void register_render(CLI::App& app);
void register_synth(CLI::App& app);
void register_eval(CLI::App& app);
void register_ablate(CLI::App& app);
void register_sweep(CLI::App& app);
void register_label(CLI::App& app);

void register_commands(CLI::App& app) {
  register_devices(app);
  register_bench(app);
  register_run(app);
  register_render(app);
  register_synth(app);
  register_eval(app);
  register_ablate(app);
  register_sweep(app);
  register_track(app);
  register_fit_colours(app);
  register_label(app);
  auto* train = app.add_subcommand("train", "Train a model");
  train->require_subcommand(1);
  register_train_mlp(*train);
  register_train_poselectr(*train);
  register_train_stpose(*train);
  register_train_camera_pose(*train);
  register_train_event_pose(*train);
  register_train_rmtrack(*train);
}

void register_devices(CLI::App& app) {
  auto* cmd = app.add_subcommand("devices", "List Vulkan devices with their profiles; '*' marks the selected one");
  static std::string selector;
  cmd->add_option("--device", selector, "Device index or name substring (default: VKPOSE_DEVICE, else best)");
  cmd->callback([] {
    uint32_t selected = 0;
    auto profiles = Device::list(selector, &selected);
    for (const auto& p : profiles) {
      fmt::print("{} [{}] {}\n{}\n", p.index == selected ? '*' : ' ', p.index, p.name, p.describe());
    }
    // Under mpirun: which device each rank takes (node-local rank l takes the l-th of the best kind by default).
    World& world = World::get();
    if (!world.distributed()) return;
    std::string mine = fmt::format("rank {} (node-local rank {} of {}): [{}] {}", world.rank(), world.local_rank(),
                                   world.local_size(), selected, profiles[selected].name);
    std::vector<std::string> lines = world.gather(mine, "listing each rank's device");
    for (const std::string& line : lines) fmt::print("{}\n", line);
  });
}

}  // namespace vkp::cli
