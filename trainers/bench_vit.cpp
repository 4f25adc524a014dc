// `vkpose bench vit`: RMTrack's ViT encoder (paper 004: 14 blocks x 384, MLP 1152, 6 heads, 196 patch tokens +
// the class token) at batch 8. Reports the forward (evaluation graph) and the full training step (forward,
// backward, Adam) as medians of replays after a warm-up, then one profiled step split into attention kernels,
// GEMMs and everything else by per-dispatch timestamps. PyTorch runs the same model in the same invocation
// (scripts/bench_torch_vit.py) when python3 can import torch.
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
#include "models/vit.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"

namespace vkp::cli {

namespace {

struct Options {
  int repeats = 5;
  int64_t batch = 8;
  int64_t depth = 14;
  int64_t tokens = 196;  // 14 x 14 patches of RMTrack's 112 x 112 input (paper 004, section 3.2)
  bool torch = true;
  bool profile_table = false;
  std::string torch_script;  // empty: scripts/bench_torch_vit.py of this source tree
  std::string python;        // empty: VKPOSE_PYTHON, else /usr/bin/python3 if present, else python3
};

constexpr int64_t kOutputs = 6;  // a 6-value head on the class token, as RMTrack's pose head (eq. 4's fc)

std::vector<float> random_data(int64_t count, uint64_t seed) {
  Rng rng(seed, "bench_vit");
  std::vector<float> v(static_cast<size_t>(count));
  for (float& x : v) x = float(rng.uniform(-1.0, 1.0));
  return v;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

template <typename Fn>
double median_ms(int repeats, Fn&& fn) {
  fn();  // warm-up: pipeline creation, first touch of memory
  std::vector<double> ms;
  for (int i = 0; i < repeats; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    fn();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  return median(ms);
}

double load_average() {
  std::ifstream f("/proc/loadavg");
  double one = -1;
  f >> one;
  return one;
}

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

std::string find_torch_script(const Options& o) {
  if (!o.torch_script.empty()) return o.torch_script;
  // This file is trainers/bench_vit.cpp of the source tree; the script lives in its scripts/.
  std::filesystem::path source = std::filesystem::path(__FILE__).parent_path().parent_path();
  return (source / "scripts" / "bench_torch_vit.py").string();
}

std::string find_python(const Options& o) {
  if (!o.python.empty()) return o.python;
  if (const char* env = std::getenv("VKPOSE_PYTHON")) return env;
  // Debian's python3-torch lives in the system interpreter, which a pyenv shim may hide.
  if (std::filesystem::exists("/usr/bin/python3")) return "/usr/bin/python3";
  return "python3";
}

// Runs the PyTorch script; its last output line is a JSON object. Returns it, or an object with "error".
nlohmann::json run_torch(const Options& o) {
  std::string script = find_torch_script(o);
  if (!std::filesystem::exists(script)) return {{"error", "script " + script + " not found (--torch-script)"}};
  std::string cmd = fmt::format("'{}' '{}' --batch {} --tokens {} --depth {} --repeats {} --outputs {} 2>&1",
                                find_python(o), script, o.batch, o.tokens, o.depth, o.repeats, kOutputs);
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(cmd.c_str(), "r"), pclose);
  if (!pipe) return {{"error", "could not start: " + cmd}};
  std::string output, last;
  std::array<char, 4096> buffer;
  while (fgets(buffer.data(), int(buffer.size()), pipe.get())) output += buffer.data();
  size_t end = output.find_last_not_of("\n");
  if (end == std::string::npos) return {{"error", "no output from: " + cmd}};
  size_t begin = output.rfind('\n', end);
  last =
      output.substr(begin == std::string::npos ? 0 : begin + 1, end + 1 - (begin == std::string::npos ? 0 : begin + 1));
  nlohmann::json j = nlohmann::json::parse(last, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return {{"error", "unexpected output: " + output}};
  return j;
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
    fmt::print("vkpose forward:       {:9.1f} ms  ({} dispatches)\n", forward_ms, step.stats().nodes);
  }
  Breakdown parts;
  std::vector<OpTime> times;
  {
    Built b = build(dev, store, o, true);
    Adam adam(*b.graph, {.lr = 1e-4});
    CompiledStep step = b.graph->compile();
    upload_batch(step, b, o);
    step_ms = median_ms(o.repeats, [&] { step.run(); });
    fmt::print("vkpose training step: {:9.1f} ms  ({} dispatches, {} barriers, arena {:.0f} MiB), loss {:.4f}\n",
               step_ms, step.stats().nodes, step.stats().barriers, double(step.stats().arena_bytes) / (1 << 20),
               step.read_scalar(b.loss));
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
  vit->add_option("--repeats", options.repeats, "Timed runs (after one warm-up); the median is shown");
  vit->add_option("--batch", options.batch, "Batch size");
  vit->add_option("--depth", options.depth, "Transformer blocks");
  vit->add_option("--tokens", options.tokens, "Patch tokens per image (the class token is added)");
  vit->add_flag("!--no-torch", options.torch, "Skip the PyTorch comparison");
  vit->add_flag("--profile", options.profile_table, "Print every op of the profiled step");
  vit->add_option("--torch-script", options.torch_script, "Path of scripts/bench_torch_vit.py");
  vit->add_option("--python", options.python,
                  "Python interpreter with torch (default: VKPOSE_PYTHON, /usr/bin/python3)");
  vit->callback([] { run_bench_vit(options); });
}

}  // namespace vkp::cli
