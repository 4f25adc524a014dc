// The vkpose command line.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <new>
#include <string>
#include <iostream>

#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "trainers/cli/commands.h"

namespace {

// The status for a run during which the validation layer reported an error (VKPOSE_VALIDATION=1); distinct
// from 1 (an error vkpose reported) and from CLI11's command-line errors (100 and up).
constexpr int kValidationErrorStatus = 3;

// A validation error fails the run even when the command otherwise succeeded: it means the results cannot be
// trusted on another driver. Counted at exit, so errors from any device the command opened are included.
int exit_status(int status) {
  int errors = vkp::Device::validation_error_count().load();
  if (errors > 0) {
    std::fprintf(stderr, "vkpose: %d Vulkan validation error(s)\n", errors);
    status = kValidationErrorStatus;
  }
  vkp::World::finalize();
  return status;
}

// An error on one rank of a data-parallel job names the rank and ends every rank (the others would wait for it
// in their next all-reduce).
int fail_with(const char* kind, const std::string& message) {
  vkp::World* world = nullptr;
  try {
    world = &vkp::World::get();
  } catch (const vkp::Error&) {  // the error being reported is the world's own (VKPOSE_MPI_TIMEOUT)
  }
  std::string where = world ? world->label() : "";
  bool named = !where.empty() && message.rfind(where, 0) == 0;
  if (where.empty() || named)
    std::fprintf(stderr, "vkpose: %s: %s\n", kind, message.c_str());
  else
    std::fprintf(stderr, "vkpose: %s: %s: %s\n", kind, where.c_str(), message.c_str());
  if (world && world->distributed()) world->abort(1);
  return exit_status(1);
}

// The commands that run data-parallel under mpirun (and `devices`, which prints each rank's device). Any other is
// refused there instead of running once per rank side by side, each writing the same outputs.
void check_runs_under_mpi(int argc, char** argv) {
  if (!vkp::World::get().distributed()) return;
  std::string words;
  for (int i = 1, taken = 0; i < argc && taken < 2; ++i)
    if (argv[i][0] != '-') words += (taken++ ? " " : "") + std::string(argv[i]);
  for (const char* allowed : {"devices", "train mlp", "train rmtrack", "train poselectr", "train stpose",
                              "train event-pose", "train camera-pose", "bench allreduce", "bench ddp"})
    if (words == allowed || (words.rfind(allowed, 0) == 0 && std::string(allowed) == "devices")) return;
  vkp::fail("'vkpose {}' does not run data-parallel; under mpirun only the train commands, bench allreduce, bench "
            "ddp and devices do (run it without mpirun)",
            words);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vkpose: pose-estimation training on any Vulkan device"};
  app.footer(
      "Exit status: 0 on success, 1 on an error, 100-127 on a command-line error, 3 when VKPOSE_VALIDATION=1\n"
      "and the Vulkan validation layer reported any error during the run (even if the command otherwise\n"
      "succeeded; the count is printed to stderr).");
  app.require_subcommand(1);
  try {
    // Started by mpirun, this process is one rank of a data-parallel job: only rank 0 prints progress and results
    // (VKPOSE_ALL_RANKS_PRINT=1 keeps every rank's standard output); errors come from any rank.
    vkp::World& world = vkp::World::get();
    const char* all_print = std::getenv("VKPOSE_ALL_RANKS_PRINT");
    if (world.distributed() && !world.root() && !(all_print && std::string(all_print) == "1"))
      if (!std::freopen("/dev/null", "w", stdout)) vkp::fail("rank {}: cannot silence its standard output", world.rank());
    check_runs_under_mpi(argc, argv);
    vkp::cli::register_commands(app);
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return exit_status(app.exit(e));
  } catch (const vkp::Error& e) {
    return fail_with("error", e.what());
  } catch (const std::filesystem::filesystem_error& e) {  // one the commands did not wrap: still name the path
    std::string paths = e.path1().string();
    if (!e.path2().empty()) paths += " -> " + e.path2().string();
    return fail_with("error", paths + ": " + e.code().message());
  } catch (const std::bad_alloc&) {
    return fail_with("error", "out of host memory");
  } catch (const std::exception& e) {
    return fail_with("unexpected error", e.what());
  }
  return exit_status(0);
}
