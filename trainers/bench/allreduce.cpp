// `vkpose bench allreduce` (under mpirun): the gradient all-reduce of data-parallel training on the host buffers the
// step reduces, at the gradient sizes of the models, whole and in buckets, against this machine's memory bandwidth
// (a memcpy of the same size). Bus bandwidth is NCCL's convention: algorithm bandwidth x 2 (N - 1) / N, what each
// rank's links carry in a ring all-reduce.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "runtime/distributed.h"
#include "runtime/error.h"
#include "trainers/bench/support.h"

namespace vkp::cli {

namespace {

struct Options {
  // Parameter counts: ResNet50 and VGG19 (torchvision's), RMTrack's paper model (`bench ddp --model paper`) and
  // STPose's (`train stpose --paper-size` prints it), then plain sizes.
  std::vector<std::string> sizes = {"resnet50=25557032", "vgg19=143667240", "rmtrack=21550000", "stpose=41010000",
                                    "4MiB=1048576", "64MiB=16777216"};
  double bucket_mb = 25;
  int repeats = 5;
};

struct Size {
  std::string name;
  size_t floats = 0;
};

Size parse_size(const std::string& text) {
  Size s;
  const size_t eq = text.find('=');
  s.name = eq == std::string::npos ? text : text.substr(0, eq);
  const std::string count = eq == std::string::npos ? text : text.substr(eq + 1);
  try {
    size_t used = 0;
    s.floats = std::stoull(count, &used);
    if (used != count.size() || s.floats == 0) throw std::invalid_argument(count);
  } catch (const std::exception&) {
    fail("bench allreduce: --sizes takes NAME=FLOATS or FLOATS, got '{}'", text);
  }
  return s;
}

void run_bench_allreduce(const Options& o) {
  World& world = World::get();
  const int n = world.size();
  fmt::print("all-reduce (sum, in place, float32) over {} rank(s){}; median of {} after a warm-up; load {:.2f}\n", n,
             n > 1 ? "" : " (one rank: the collectives do nothing; run under mpirun -np 2 or more)", o.repeats,
             bench::load_average());
  fmt::print("{:<12} {:>10} {:>12} {:>12} {:>12} {:>14} {:>12}\n", "gradients", "MiB", "whole ms", "bus GB/s",
             "buckets ms", "memcpy GB/s", "bus/memcpy");
  for (const std::string& text : o.sizes) {
    const Size size = parse_size(text);
    std::vector<float> data = bench::random_data(int64_t(size.floats), 1), copy(size.floats);
    const double bytes = double(size.floats) * 4;
    const double whole = bench::slowest_rank(
        bench::median_ms(o.repeats, [&] { world.sum(data.data(), data.size(), "bench allreduce"); }));
    const size_t bucket = std::max<size_t>(1, size_t(o.bucket_mb * 1024 * 1024 / 4));
    const double buckets = bench::slowest_rank(bench::median_ms(o.repeats, [&] {
      for (size_t first = 0; first < data.size(); first += bucket)
        world.start_sum(data.data() + first, std::min(bucket, data.size() - first));
      world.finish("bench allreduce (buckets)");
    }));
    const double memcpy_ms =
        bench::median_ms(o.repeats, [&] { std::memcpy(copy.data(), data.data(), size_t(bytes)); });
    const double bus = n > 1 ? bytes * 2 * (n - 1) / n / (whole * 1e6) : 0;
    const double copy_rate = bytes / (memcpy_ms * 1e6);
    fmt::print("{:<12} {:>10.1f} {:>12.2f} {:>12.2f} {:>12.2f} {:>14.2f} {:>12.2f}\n", size.name, bytes / (1 << 20),
               whole, bus, buckets, copy_rate, bus / copy_rate);
  }
  fmt::print("(buckets: {:g} MiB each, started together and finished together, as a step with overlap does)\n",
             o.bucket_mb);
}

}  // namespace

void register_bench_allreduce(CLI::App& bench) {
  auto* cmd = bench.add_subcommand(
      "allreduce", "Gradient all-reduce bandwidth at the models' gradient sizes (run under mpirun -np N)");
  static Options options;
  cmd->add_option("--sizes", options.sizes, "Gradient buffers as NAME=FLOATS (or FLOATS)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--bucket-mb", options.bucket_mb, "Bucket size of the bucketed all-reduce")
      ->check(CLI::Range(0.001, 65536.0))
      ->capture_default_str();
  cmd->add_option("--repeats", options.repeats, "Timed runs (after one warm-up); the median is shown")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->callback([] { run_bench_allreduce(options); });
}

}  // namespace vkp::cli
