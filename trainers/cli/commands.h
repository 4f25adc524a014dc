#pragma once
namespace CLI {
class App;
}
namespace vkp::cli {
// Adds every subcommand (devices, bench, train, ...) to the app; each runs from its callback.
void register_commands(CLI::App& app);
}  // namespace vkp::cli
