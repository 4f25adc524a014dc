// The vkpose command line.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>

#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/commands.h"

int main(int argc, char** argv) {
  CLI::App app{"vkpose: pose-estimation training on any Vulkan device"};
  app.require_subcommand(1);
  vkp::cli::register_commands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const vkp::Error& e) {
    std::fprintf(stderr, "vkpose: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vkpose: unexpected error: %s\n", e.what());
    return 1;
  }
  return 0;
}
