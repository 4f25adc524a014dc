// The vkpose command line.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <new>
#include <string>
#include <iostream>

#include "runtime/device.h"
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
  if (errors == 0) return status;
  std::fprintf(stderr, "vkpose: %d Vulkan validation error(s)\n", errors);
  return kValidationErrorStatus;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"vkpose: pose-estimation training on any Vulkan device"};
  app.footer(
      "Exit status: 0 on success, 1 on an error, 100-127 on a command-line error, 3 when VKPOSE_VALIDATION=1\n"
      "and the Vulkan validation layer reported any error during the run (even if the command otherwise\n"
      "succeeded; the count is printed to stderr).");
  app.require_subcommand(1);
  vkp::cli::register_commands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return exit_status(app.exit(e));
  } catch (const vkp::Error& e) {
    std::fprintf(stderr, "vkpose: error: %s\n", e.what());
    return exit_status(1);
  } catch (const std::filesystem::filesystem_error& e) {  // one the commands did not wrap: still name the path
    std::string paths = e.path1().string();
    if (!e.path2().empty()) paths += " -> " + e.path2().string();
    std::fprintf(stderr, "vkpose: error: %s: %s\n", paths.c_str(), e.code().message().c_str());
    return exit_status(1);
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "vkpose: error: out of host memory\n");
    return exit_status(1);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vkpose: unexpected error: %s\n", e.what());
    return exit_status(1);
  }
  return exit_status(0);
}
