// `vkpose sweep --grid lr=1e-3,1e-4 --grid batch=32,50 --metric M --out DIR -- train camera-pose --data D ...`:
// runs the training command once per grid point (this executable, the point's options appended, `--metrics
// DIR/<point>.json`), each run's output in DIR/<point>.log; points whose metrics file exists are not run again.
// Prints the table of every point's figures, best first by --metric (trainers/tools/sweep.h).
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>

#include "runtime/error.h"
#include "trainers/cli/option_checks.h"
#include "trainers/tools/sweep.h"

extern char** environ;

namespace vkp::cli {

namespace {

namespace fs = std::filesystem;

struct SweepOptions {
  std::vector<std::string> grid, command;
  std::string metric, out;
  bool maximize = false;
};

// Runs argv with stdout and stderr into `log`; the exit status (128 + signal when killed).
int run_logged(const std::vector<std::string>& argv, const std::string& log) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = 0;
  const int err = posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (err != 0) fail("sweep: could not start '{}': {}", argv[0], std::strerror(err));
  int status = 0;
  if (waitpid(pid, &status, 0) < 0) fail("sweep: waiting for '{}' failed", argv[0]);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

std::string last_lines(const std::string& path, size_t n) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(f, line);) lines.push_back(line);
  std::string out;
  for (size_t i = lines.size() > n ? lines.size() - n : 0; i < lines.size(); ++i) out += "    " + lines[i] + "\n";
  return out;
}

void run_sweep(const SweepOptions& o) {
  check_sweep_metric(o.metric);  // before any run
  std::vector<GridAxis> axes;
  for (const std::string& g : o.grid) axes.push_back(parse_grid_axis(g));
  const std::vector<std::map<std::string, std::string>> points = expand_grid(axes);
  fs::create_directories(o.out);
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  fmt::print("sweep: {} point(s) of `vkpose {}`; runs in {}\n", points.size(), fmt::join(o.command, " "), o.out);
  std::vector<SweepRow> rows;
  size_t reused = 0, failed = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const std::string name = grid_point_name(points[i]);
    const std::string metrics = (fs::path(o.out) / (name + ".json")).string();
    const std::string log = (fs::path(o.out) / (name + ".log")).string();
    if (fs::exists(metrics)) {
      ++reused;
      fmt::print("[{}/{}] {}: done before, reusing {}\n", i + 1, points.size(), name, metrics);
      rows.push_back({points[i], read_run_metrics(metrics)});
      continue;
    }
    std::vector<std::string> argv = {self};
    argv.insert(argv.end(), o.command.begin(), o.command.end());
    for (const auto& [k, v] : points[i]) argv.insert(argv.end(), {"--" + k, v});
    argv.insert(argv.end(), {"--metrics", metrics});
    fmt::print("[{}/{}] {} ...", i + 1, points.size(), name);
    std::fflush(stdout);
    const auto begin = std::chrono::steady_clock::now();
    const int status = run_logged(argv, log);
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
    if (status != 0 || !fs::exists(metrics)) {
      ++failed;
      fmt::print(" failed (exit {}, {:.1f} s); the end of {}:\n{}", status, s, log, last_lines(log, 5));
      continue;
    }
    fmt::print(" {:.1f} s\n", s);
    rows.push_back({points[i], read_run_metrics(metrics)});
  }
  fmt::print("\n{} run(s), {} reused, {} failed; best first by {}:\n", points.size(), reused, failed, o.metric);
  fmt::print("{}", format_sweep_table(rows, o.metric, o.maximize));
  if (failed)
    fail("sweep: {} of {} runs failed (their logs are in {}); run the sweep again to retry them", failed, points.size(),
         o.out);
}

}  // namespace

void register_sweep(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "sweep", "Run a training command over a hyper-parameter grid (resumable) and rank the points by a metric");
  static SweepOptions o;
  cmd->add_option("--grid", o.grid, "An axis key=v1,v2,... (the command's --key); repeat for more axes")->required();
  cmd->add_option("--metric", o.metric,
                  "The figure of each run's --metrics JSON to rank by: a validation one (val_*) or a training one; "
                  "test_* figures are refused")
      ->required();
  cmd->add_flag("--maximize", o.maximize, "Higher is better (default: lower)");
  cmd->add_option("--out", o.out, "Directory of each point's metrics JSON and log")->required()->check(output_dir());
  cmd->add_option("command", o.command, "After --: the vkpose command to run, e.g. train camera-pose --data D")
      ->required();
  cmd->callback([] { run_sweep(o); });
}

}  // namespace vkp::cli
