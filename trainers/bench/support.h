#pragma once
// What every `vkpose bench ...` command shares: the median of timed repeats after a warm-up, seeded random inputs,
// the machine's load (benchmarks print it, since other jobs on the cores move every figure), the process's CPU
// time, and running a PyTorch comparison script whose last output line is a JSON object.
#include <chrono>
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace vkp::bench {

double median(std::vector<double> v);

// The wall time of the last median_ms's warm-up run: the first run of a compiled step, where lavapipe compiles
// every kernel its disk cache does not hold (LLVM, milliseconds to seconds each), so every bench reports the
// first step beside the steady state.
double& first_run_ms();

// Runs fn once (pipeline creation, first touch of memory), then `repeats` times; the median wall time in ms.
template <typename Fn>
double median_ms(int repeats, Fn&& fn) {
  const auto first = std::chrono::steady_clock::now();
  fn();
  first_run_ms() = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - first).count();
  std::vector<double> ms;
  for (int i = 0; i < repeats; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  return median(ms);
}

// Uniform in [lo, hi), from the project's seeded generator.
std::vector<float> random_data(int64_t count, uint64_t seed, double lo = -1.0, double hi = 1.0);

// Under mpirun: the largest of every rank's `ms` (a collective ends for all when the slowest rank finishes).
double slowest_rank(double ms);

double load_average();    // the 1-minute figure of /proc/loadavg, -1 where unreadable
double process_cpu_ms();  // user + system time of the whole process, lavapipe's worker threads included

// `explicit_python` when given, else $VKPOSE_PYTHON, else /usr/bin/python3 (Debian's python3-torch lives in the
// system interpreter, which a pyenv shim may hide), else python3.
std::string find_python(const std::string& explicit_python);
// `explicit_path` when given, else <name> in $VKPOSE_SCRIPTS_DIR, else in the scripts folder beside the
// executable (<build>/scripts, or <prefix>/share/vkpose/scripts once installed); an Error names where it looked.
std::string find_script(const std::string& explicit_path, const std::string& name);
// What find_script("", name) finds, for a --help default: the path, or "not found".
std::string script_default(const std::string& name);
// Runs `command` (stderr is not captured); its last non-empty output line parsed as a JSON object, or an object
// with "error" saying what went wrong.
nlohmann::json run_json_command(const std::string& command);

}  // namespace vkp::bench
