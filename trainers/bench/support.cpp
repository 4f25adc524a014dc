#include "trainers/bench/support.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/random.h"

namespace vkp::bench {

double& first_run_ms() {
  static thread_local double ms = 0;
  return ms;
}

double slowest_rank(double ms) {
  World& world = World::get();
  if (!world.distributed()) return ms;
  std::vector<double> all(size_t(world.size()), 0.0);
  all[size_t(world.rank())] = ms;
  world.sum(all.data(), all.size(), "collecting the timings");
  return *std::max_element(all.begin(), all.end());
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

std::vector<float> random_data(int64_t count, uint64_t seed, double lo, double hi) {
  Rng rng(seed, "bench");
  std::vector<float> v(static_cast<size_t>(count));
  for (float& x : v) x = float(rng.uniform(lo, hi));
  return v;
}

double load_average() {
  std::ifstream f("/proc/loadavg");
  double one = -1;
  f >> one;
  return one;
}

double process_cpu_ms() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) * 1e3 + double(t.tv_nsec) * 1e-6;
}

std::string find_python(const std::string& explicit_python) {
  if (!explicit_python.empty()) return explicit_python;
  if (const char* env = std::getenv("VKPOSE_PYTHON")) return env;
  if (std::filesystem::exists("/usr/bin/python3")) return "/usr/bin/python3";
  return "python3";
}

std::string find_script(const std::string& explicit_path, const std::string& name) {
  namespace fs = std::filesystem;
  if (!explicit_path.empty()) return explicit_path;
  if (const char* dir = std::getenv("VKPOSE_SCRIPTS_DIR")) return (fs::path(dir) / name).string();
  // Beside the executable: <build>/scripts in the build tree (trainers/CMakeLists.txt copies them there), and
  // <prefix>/share/vkpose/scripts after `cmake --install`.
  std::error_code error;
  const fs::path exe_dir = fs::read_symlink("/proc/self/exe", error).parent_path();
  const fs::path candidates[] = {exe_dir / "scripts", exe_dir.parent_path() / "share" / "vkpose" / "scripts"};
  for (const fs::path& dir : candidates) {
    if (fs::exists(dir / name, error)) return (dir / name).string();
  }
  throw Error(fmt::format("{} not found in {} or {}: pass its path, or set VKPOSE_SCRIPTS_DIR", name,
                          candidates[0].string(), candidates[1].string()));
}

std::string script_default(const std::string& name) {
  try {
    return find_script("", name);
  } catch (const Error&) {
    return name + " not found beside the executable";
  }
}

nlohmann::json run_json_command(const std::string& command) {
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(command.c_str(), "r"), pclose);
  if (!pipe) return {{"error", "could not start: " + command}};
  std::string output, last;
  std::array<char, 4096> buffer;
  while (fgets(buffer.data(), int(buffer.size()), pipe.get())) {
    output += buffer.data();
    const std::string line = buffer.data();
    if (line.find_first_not_of(" \n") != std::string::npos) last = line;
  }
  if (last.empty()) return {{"error", "no output from: " + command}};
  nlohmann::json j = nlohmann::json::parse(last, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return {{"error", "unexpected output of " + command + ": " + output}};
  return j;
}

}  // namespace vkp::bench
