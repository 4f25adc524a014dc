// `vkpose bench deform`: multi-scale deformable attention at STPose's encoder size (PoET's 4 levels of a 256x256
// image at strides 8..64, 8 heads, D 32, 4 points, Q = S, batch 2): forward, and forward + backward with each
// value-gradient form, as compiled steps (median of repeats), with the device time per kernel.
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include "layers/ops/deformable_attention.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bench/support.h"

namespace vkp::cli {

namespace {

using bench::median;
using bench::process_cpu_ms;

struct Options {
  int image = 256;
  int batch = 2;
  int heads = 8;
  int dim = 32;
  int points = 4;
  int repeats = 5;
};

struct Timing {
  double wall_ms = 0, cpu_ms = 0;
  std::vector<OpTime> ops;  // device time per op, last run
};

Timing time_step(CompiledStep& step, int repeats) {
  step.run();  // warm-up: pipeline creation, first touch of memory
  std::vector<double> wall, cpu;
  for (int i = 0; i < repeats; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    double c0 = process_cpu_ms();
    step.run();
    cpu.push_back(process_cpu_ms() - c0);
    wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  return {median(wall), median(cpu), step.profile()};
}

// One graph: the op on fixed random inputs, with its backward when `path` is given.
Timing time_deform(const std::shared_ptr<Device>& dev, const Options& o, bool backward, DeformValueGrad path) {
  std::vector<SpatialShape> levels;
  for (int stride = 8; stride <= 64; stride *= 2) levels.push_back({o.image / stride, o.image / stride});
  const int64_t n = o.batch, s = total_spatial_size(levels), m = o.heads, d = o.dim, l = int64_t(levels.size());
  const int64_t q = s, p = o.points;
  Rng rng(1, "bench deform");
  auto random = [&](int64_t count, double lo, double hi) {
    std::vector<float> v(static_cast<size_t>(count));
    for (float& x : v) x = float(rng.uniform(lo, hi));
    return v;
  };
  // Each query samples around its own position on its level's grid (the encoder's reference points), a few
  // pixels away, with weights that sum to 1 per head as after the softmax.
  std::vector<float> locations(size_t(n * q * m * l * p * 2));
  std::vector<int64_t> starts = level_start_index(levels);
  for (int64_t i = 0; i < int64_t(locations.size()) / 2; ++i) {
    int64_t query = (i / (m * l * p)) % q;
    int64_t own = int64_t(std::upper_bound(starts.begin(), starts.end(), query) - starts.begin()) - 1;
    int64_t pos = query - starts[size_t(own)], w = levels[size_t(own)].w, h = levels[size_t(own)].h;
    locations[size_t(2 * i)] = float((double(pos % w) + 0.5 + rng.uniform(-3, 3)) / double(w));
    locations[size_t(2 * i + 1)] = float((double(pos / w) + 0.5 + rng.uniform(-3, 3)) / double(h));
  }
  Graph g(dev, Graph::Mode::Capture);
  Tensor value = g.constant("value", {n, s, m, d}, random(n * s * m * d, -1, 1), backward);
  Tensor loc = g.constant("sampling_locations", {n, q, m, l, p, 2}, locations, backward);
  Tensor weights =
      g.constant("attention_weights", {n, q, m, l, p}, random(n * q * m * l * p, 0, 2.0 / double(l * p)), backward);
  Tensor out = ms_deform_attn_core(value, levels, loc, weights, {path});
  if (backward) {
    g.backward_from(out, g.constant("grad_out", out.shape(), random(out.numel(), -1, 1)));
    for (Tensor t : {value, loc, weights}) g.retain(g.grad(t));
  } else {
    g.retain(out);
  }
  CompiledStep step = g.compile(/*profile=*/true);
  return time_step(step, o.repeats);
}

double device_ms(const Timing& t, const std::string& prefix = "") {
  double total = 0;
  for (const OpTime& op : t.ops)
    if (op.op.rfind(prefix, 0) == 0) total += op.total_ms;
  return total;
}

void run_bench_deform(const Options& o) {
  if (o.repeats < 1) fail("bench deform: --repeats must be at least 1");
  if (o.image < 64 || o.image % 64 != 0) fail("bench deform: --image {} must be a positive multiple of 64", o.image);
  std::shared_ptr<Device> dev = Device::open();
  const DeviceProfile& profile = dev->profile();
  int64_t s = 0;
  for (int stride = 8; stride <= 64; stride *= 2) s += int64_t(o.image / stride) * (o.image / stride);
  fmt::print("device: {} (kernel profile {}, float32 atomic add {})\n", profile.name, to_string(profile.kernel_profile),
             profile.float32_atomic_add ? "yes" : "no");
  fmt::print(
      "ms_deform_attn: batch {}, 4 levels of a {}x{} image (S = Q = {}), {} heads, D {}, {} points; median of {}\n",
      o.batch, o.image, o.image, s, o.heads, o.dim, o.points, o.repeats);
  fmt::print(
      "Auto picks the {} value gradient on this device\n",
      resolve_value_grad(profile, DeformValueGrad::Auto) == DeformValueGrad::Atomic ? "atomic" : "deterministic");

  Timing fwd = time_deform(dev, o, false, DeformValueGrad::Auto);
  fmt::print("{:<34} {:>10} {:>10} {:>12}\n", "step", "wall ms", "cpu ms", "device ms");
  fmt::print("{:<34} {:>10.2f} {:>10.2f} {:>12.2f}\n", "forward", fwd.wall_ms, fwd.cpu_ms, device_ms(fwd));
  std::vector<std::pair<std::string, DeformValueGrad>> paths = {{"deterministic", DeformValueGrad::Deterministic}};
  if (profile.float32_atomic_add) paths.push_back({"atomic", DeformValueGrad::Atomic});
  for (const auto& [label, path] : paths) {
    Timing both = time_deform(dev, o, true, path);
    double backward_device = device_ms(both, "ms_deform_attn_backward");
    fmt::print("{:<34} {:>10.2f} {:>10.2f} {:>12.2f}\n", "forward + backward (" + label + ")", both.wall_ms,
               both.cpu_ms, device_ms(both));
    fmt::print("{:<34} {:>10.2f} {:>10.2f} {:>12.2f}\n", "  backward alone (" + label + ")", both.wall_ms - fwd.wall_ms,
               both.cpu_ms - fwd.cpu_ms, backward_device);
    for (const OpTime& op : both.ops)
      if (op.op.rfind("ms_deform_attn_backward", 0) == 0)
        fmt::print("    {:<30} {:>10} {:>10} {:>12.2f}\n", op.op, "", "", op.total_ms);
  }
}

}  // namespace

void register_bench_deform(CLI::App& bench) {
  auto* deform = bench.add_subcommand("deform", "Multi-scale deformable attention forward / backward (STPose size)");
  static Options options;
  deform->add_option("--image", options.image, "Image side in pixels (levels at strides 8, 16, 32, 64)")
      ->check(CLI::PositiveNumber);
  deform->add_option("--batch", options.batch, "Batch size")->check(CLI::PositiveNumber);
  deform->add_option("--heads", options.heads, "Attention heads")->check(CLI::PositiveNumber);
  deform->add_option("--dim", options.dim, "Head dimension D")->check(CLI::PositiveNumber);
  deform->add_option("--points", options.points, "Sampling points per level")->check(CLI::PositiveNumber);
  deform->add_option("--repeats", options.repeats, "Timed runs (after one warm-up); the median is shown")
      ->check(CLI::PositiveNumber);
  deform->callback([] { run_bench_deform(options); });
}

}  // namespace vkp::cli
