// `vkpose bench vit`: RMTrack's ViT encoder (the RMTrack paper: 14 blocks x 384, MLP 1152, 6 heads, 196 patch tokens +
// the class token) at batch 8. Reports the forward (evaluation graph) and the full training step (forward,
// backward, Adam) as medians of replays after a warm-up, then one profiled step split into attention kernels,
// GEMMs and everything else by per-dispatch timestamps. PyTorch runs the same model in the same invocation
// (scripts/bench_torch_vit.py) when python3 can import torch.
#include "models/vit.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "layers/linear.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bench/support.h"

namespace vkp::cli {

namespace {

using bench::load_average;
using bench::median;
using bench::median_ms;
using bench::random_data;

struct Options {
  int repeats = 5;
  int64_t batch = 8;
  int64_t depth = 14;
  int64_t tokens = 196;  // 14 x 14 patches of RMTrack's 112 x 112 input (the RMTrack paper, section 3.2)
  bool torch = true;
  bool profile_table = false;
  std::string torch_script;  // empty: found by bench::find_script
  std::string python;        // empty: VKPOSE_PYTHON, else /usr/bin/python3 if present, else python3
};

constexpr int64_t kOutputs = 6;  // a 6-value head on the class token, as RMTrack's pose head (eq. 4's fc)

// The benchmark model: tokens -> ViT -> fc(cls) -> MSE against a target; with `train` the backward and Adam.
struct Built {
  std::unique_ptr<Graph> graph;
  Tensor tokens, target, loss;
};

Built build(const std::shared_ptr<Device>& dev, const std::shared_ptr<ParameterStore>& store, const Options& o,
            bool train) {
  Built b;
  b.graph = std::make_unique<Graph>(dev, Graph::Mode::Capture, store);
  Graph& g = *b.graph;
  g.training = train;
  VitConfig config;
  config.depth = o.depth;
  VisionTransformer vit(g, "vit", config);
  Linear head(g, "head", config.width, kOutputs);
  b.tokens = g.input("tokens", {o.batch, o.tokens, config.width});
  b.target = g.input("target", {o.batch, kOutputs});
  b.loss = mse_loss(head(vit(b.tokens).cls), b.target);
  g.retain(b.loss);
  if (train) g.backward(b.loss);
  return b;
}

void upload_batch(CompiledStep& step, const Built& b, const Options& o) {
  step.upload(b.tokens, random_data(o.batch * o.tokens * 384, 1));
  step.upload(b.target, random_data(o.batch * kOutputs, 2));
}

// Attention kernels, GEMMs (linear / matmul, their padding copies included) and the rest, by op name.
struct Breakdown {
  double attention = 0, gemm = 0, other = 0;
  double total() const { return attention + gemm + other; }
};

Breakdown classify(const std::vector<OpTime>& times) {
  Breakdown b;
  for (const OpTime& t : times) {
    if (t.op.rfind("scaled_dot_product_attention", 0) == 0)
      b.attention += t.total_ms;
    else if (t.op == "linear" || t.op == "matmul")
      b.gemm += t.total_ms;
    else
      b.other += t.total_ms;
  }
  return b;
}

std::string find_torch_script(const Options& o) { return bench::find_script(o.torch_script, "bench_torch_vit.py"); }

// Runs the PyTorch script; its last output line is a JSON object. Returns it, or an object with "error".
nlohmann::json run_torch(const Options& o) {
  const std::string script = find_torch_script(o);
  if (!std::filesystem::exists(script)) return {{"error", "script " + script + " not found (--torch-script)"}};
  return bench::run_json_command(
      fmt::format("'{}' '{}' --batch {} --tokens {} --depth {} --repeats {} --outputs {} 2>&1",
                  bench::find_python(o.python), script, o.batch, o.tokens, o.depth, o.repeats, kOutputs));
}

void run_bench_vit(const Options& o) {
  if (o.repeats < 1) fail("bench vit: --repeats must be at least 1");
  if (o.batch < 1 || o.depth < 1 || o.tokens < 1) fail("bench vit: --batch, --depth and --tokens must be positive");
  std::shared_ptr<Device> dev = Device::open();
  fmt::print("device: {} (kernel profile {})\n", dev->profile().name, to_string(dev->profile().kernel_profile));
  fmt::print("model: ViT depth {}, width 384, MLP 1152, 6 heads, {} tokens (+ cls), batch {}; {} repeats\n", o.depth,
             o.tokens, o.batch, o.repeats);
  fmt::print("load average at start: {:.2f}\n", load_average());

  auto store = std::make_shared<ParameterStore>(7);
  double forward_ms = 0, step_ms = 0;
  {
    Built b = build(dev, store, o, false);
    CompiledStep step = b.graph->compile();
    upload_batch(step, b, o);
    forward_ms = median_ms(o.repeats, [&] { step.run(); });
    fmt::print("vkpose forward:       {:9.1f} ms  ({} dispatches; first run {:.0f} ms)\n", forward_ms,
               step.stats().nodes, bench::first_run_ms());
  }
  Breakdown parts;
  std::vector<OpTime> times;
  {
    Built b = build(dev, store, o, true);
    Adam adam(*b.graph, {.lr = 1e-4});
    CompiledStep step = b.graph->compile();
    upload_batch(step, b, o);
    step_ms = median_ms(o.repeats, [&] { step.run(); });
    fmt::print(
        "vkpose training step: {:9.1f} ms  ({} dispatches, {} barriers, arena {:.0f} MiB; first run {:.0f} ms), "
        "loss {:.4f}\n",
        step_ms, step.stats().nodes, step.stats().barriers, double(step.stats().arena_bytes) / (1 << 20),
        bench::first_run_ms(), step.read_scalar(b.loss));
  }
  {
    // The breakdown from one more step with timestamps after every dispatch (kept apart from the timings).
    Built b = build(dev, store, o, true);
    Adam adam(*b.graph, {.lr = 1e-4});
    CompiledStep step = b.graph->compile(true);
    upload_batch(step, b, o);
    step.run();
    step.run();
    times = step.profile();
    parts = classify(times);
  }
  double total = parts.total();
  auto share = [&](double ms) { return total > 0 ? 100.0 * ms / total : 0.0; };
  fmt::print("training step by device timestamps: {:.1f} ms\n", total);
  fmt::print("  attention kernels {:9.1f} ms  {:5.1f}%\n", parts.attention, share(parts.attention));
  fmt::print("  GEMM              {:9.1f} ms  {:5.1f}%\n", parts.gemm, share(parts.gemm));
  fmt::print("  other             {:9.1f} ms  {:5.1f}%\n", parts.other, share(parts.other));
  if (o.profile_table) {
    fmt::print("{}", CompiledStep::format_profile(times));
  } else {
    fmt::print("largest ops (--profile for all):\n");
    std::vector<OpTime> top(times.begin(), times.begin() + std::min<size_t>(times.size(), 8));
    fmt::print("{}", CompiledStep::format_profile(top));
  }

  if (!o.torch) return;
  fmt::print("load average before PyTorch: {:.2f}\n", load_average());
  nlohmann::json t = run_torch(o);
  if (t.contains("error")) {
    fmt::print("pytorch: not measured ({})\n", t["error"].get<std::string>());
    return;
  }
  double torch_forward = t.value("forward_ms", 0.0), torch_step = t.value("step_ms", 0.0);
  fmt::print("pytorch {} ({} threads, {}):\n", t.value("torch", "?"), t.value("threads", 0),
             t.value("blas", std::string("?")).substr(0, 60));
  fmt::print("  forward       {:9.1f} ms   vkpose / pytorch = {:.2f}\n", torch_forward,
             torch_forward > 0 ? forward_ms / torch_forward : 0.0);
  fmt::print("  training step {:9.1f} ms   vkpose / pytorch = {:.2f}\n", torch_step,
             torch_step > 0 ? step_ms / torch_step : 0.0);
  fmt::print("load average at end: {:.2f}\n", load_average());
}

}  // namespace

void register_bench_vit(CLI::App& bench) {
  auto* vit = bench.add_subcommand("vit", "RMTrack ViT (14 x 384) forward and training step, vs PyTorch CPU");
  static Options options;
  vit->add_option("--repeats", options.repeats, "Timed runs (after one warm-up); the median is shown")
      ->check(CLI::PositiveNumber);
  vit->add_option("--batch", options.batch, "Batch size")->check(CLI::PositiveNumber);
  vit->add_option("--depth", options.depth, "Transformer blocks")->check(CLI::PositiveNumber);
  vit->add_option("--tokens", options.tokens, "Patch tokens per image (the class token is added)")
      ->check(CLI::PositiveNumber);
  vit->add_flag("!--no-torch", options.torch, "Skip the PyTorch comparison");
  vit->add_flag("--profile", options.profile_table, "Print every op of the profiled step");
  vit->add_option("--torch-script", options.torch_script, "The PyTorch side")
      ->default_str(bench::script_default("bench_torch_vit.py"));
  vit->add_option("--python", options.python,
                  "Python interpreter with torch (default: VKPOSE_PYTHON, /usr/bin/python3)");
  vit->callback([] { run_bench_vit(options); });
}

}  // namespace vkp::cli
