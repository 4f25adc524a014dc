// `vkpose eval rmtrack --leave-one-out`: accuracy against the ADD(-S) threshold of objects the tracker was trained
// on and of objects it never saw (trainers/rmtrack/leave_one_out.h, the RMTrack paper's figure 5).
#include <CLI/CLI.hpp>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/option_checks.h"
#include "trainers/cli/rmtrack_options.h"
#include "trainers/rmtrack/leave_one_out.h"

namespace vkp::cli {

void register_eval_rmtrack(CLI::App& eval) {
  auto* cmd = eval.add_subcommand(
      "rmtrack", "RMTrack on trained vs never-seen objects: train without each object in turn, track its test scene");
  static RmtrackTrainOptions train;
  static LeaveOneOutConfig config;
  static std::string device_selector;
  static bool leave_one_out = false;
  static std::vector<double> init_noise = {5.0, 0.005, 0.01};
  cmd->add_flag("--leave-one-out", leave_one_out, "Required: the leave-one-out protocol (the only one so far)")
      ->required();
  cmd->add_option("--dataset", train.config.dataset, "BOP-layout dataset root")->required();
  cmd->add_option("--split", train.config.split, "Training split (one scene per object sequence)")
      ->capture_default_str();
  cmd->add_option("--test-split", config.test_split, "Split with each object's test sequence")->capture_default_str();
  cmd->add_option("--objects", config.objects, "Objects to hold out in turn (default: every one with a test scene)")
      ->delimiter(',')
      ->check(CLI::PositiveNumber);
  cmd->add_option("--weights", config.all_objects_weights,
                  "A model trained on every object (e.g. the demo's); default: trained here with the same options");
  cmd->add_option("--out", config.out_dir, "Checkpoints (reused when complete) and leave_one_out.json")
      ->required()
      ->check(output_dir());
  cmd->add_option("--iterations", config.track.iterations, "Refinement iterations per frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--align", config.track.align_steps,
                  "Then this many steps per frame of render-and-compare alignment by optical flow (as `vkpose track`)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--init-noise", init_noise, "First-frame noise: rotation_deg,xy_m,z_m")
      ->delimiter(',')
      ->expected(3)
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--track-seed", config.track.seed, "Seed of the first frame's noise")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  add_rmtrack_train_options(*cmd, train);
  cmd->add_option("--device", device_selector, "Device index or name substring");
  cmd->callback([] {
    train.resolve_model();
    config.train = train.config;
    config.train.val_carve.fraction = 0;  // the test sequences are the held-out data
    config.track.init_noise = {init_noise[0], init_noise[1], init_noise[2], 0.5};
    auto device = Device::open({.selector = device_selector});
    fmt::print("device: {} ({})\n", device->profile().name, device->profile().type_name());
    print_rmtrack_train_setup(config.train);
    LeaveOneOutCallbacks callbacks;
    callbacks.log = [](const std::string& line) {
      fmt::print("{}\n", line);
      std::fflush(stdout);
    };
    callbacks.train.progress = [](int step, float loss, double rate) {
      if (step % 100 == 0) fmt::print("  step {:>6}  loss {:.6f}  {:.2f} steps/s\n", step, loss, rate);
      std::fflush(stdout);
    };
    const LeaveOneOutResult r = rmtrack_leave_one_out(device, config, callbacks);
    fmt::print(
        "\nADD(-S) accuracy of tracking each object's test sequence ({} iteration(s) per frame{}): trained on "
        "every object (trained) vs on every other object (unseen); held: the initial pose held fixed\n",
        config.track.iterations,
        config.track.align_steps ? fmt::format(", then {} alignment step(s)", config.track.align_steps) : "");
    fmt::print("{}", format_leave_one_out_table(r, config.thresholds));
    fmt::print("wrote {}/leave_one_out.json\n", config.out_dir);
  });
}

}  // namespace vkp::cli
