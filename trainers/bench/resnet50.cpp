// `vkpose bench resnet50`: ResNet50 at batch 4, 224x224 (issue 3's benchmark): eval forward with BN folded, a full
// training step (train-mode forward, MSE loss, backward, Adam) and the batch-1 forward, as medians of replays after
// a warm-up; conv2d GFLOP/s for every distinct ResNet50 conv shape (forward, backward data, backward weight); the
// per-op device time of the step; and PyTorch on the same CPU in the same run (scripts/bench_torch.py).
#include "models/resnet50.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "layers/ops/conv.h"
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
  int batch = 4;
  int size = 224;
  int repeats = 3;
  bool torch = true;
  bool batch1 = true;
  bool conv_shapes = true;
  bool profile = true;
  std::string torch_script;  // empty: found by bench::find_script
  std::string python;        // empty: VKPOSE_PYTHON, else /usr/bin/python3 if present, else python3
};

struct Built {
  std::unique_ptr<Graph> graph;
  Tensor image, target, logits, loss;
};

// ResNet50 over `store`: eval with BN folded, or train mode with MSE against a target, backward and Adam.
Built build(const std::shared_ptr<Device>& dev, const std::shared_ptr<ParameterStore>& store, int64_t batch,
            int64_t size, bool train) {
  Built b;
  b.graph = std::make_unique<Graph>(dev, Graph::Mode::Capture, store);
  Graph& g = *b.graph;
  g.training = train;
  b.image = g.input("image", {batch, 3, size, size});
  b.logits = build_resnet50(g, b.image, {.fold_batch_norm = !train}).logits;
  g.retain(b.logits);
  if (train) {
    b.target = g.input("target", {batch, 1000});
    b.loss = mse_loss(b.logits, b.target);
    g.retain(b.loss);
    g.backward(b.loss);
  }
  return b;
}

void upload(CompiledStep& step, const Built& b) {
  step.upload(b.image, random_data(b.image.numel(), 1));
  if (b.target.valid()) step.upload(b.target, random_data(b.target.numel(), 2));
}

// Device time by op family, for the summary line under the profile table.
std::string families(const std::vector<OpTime>& times) {
  std::map<std::string, double> by;
  double total = 0;
  for (const OpTime& t : times) {
    std::string f = t.op;
    if (f.starts_with("conv2d_backward_data"))
      f = "conv bwd data";
    else if (f.starts_with("conv2d_backward_weight") || f.starts_with("conv2d_backward_bias"))
      f = "conv bwd weight";
    else if (f == "conv2d")
      f = "conv fwd";
    else if (f.starts_with("batch_norm2d"))
      f = "batch norm";
    total += t.total_ms;
    by[f] += t.total_ms;
  }
  std::vector<std::pair<double, std::string>> sorted;
  for (const auto& [name, ms] : by) sorted.emplace_back(ms, name);
  std::sort(sorted.rbegin(), sorted.rend());
  std::string s;
  for (size_t i = 0; i < sorted.size() && i < 6; ++i)
    s += fmt::format("{}{} {:.1f}%", i ? ", " : "", sorted[i].second, 100.0 * sorted[i].first / total);
  return s;
}

void print_profile(const std::string& what, CompiledStep& step, size_t rows = 12) {
  step.run();
  step.run();
  std::vector<OpTime> times = step.profile();
  double total = 0;
  for (const OpTime& t : times) total += t.total_ms;
  fmt::print("\n{}: device time {:.1f} ms over {} dispatches; by family: {}\n", what, total, step.stats().nodes,
             families(times));
  if (times.size() > rows) {
    OpTime rest{"(other ops)", 0, 0};
    for (size_t i = rows; i < times.size(); ++i)
      rest.dispatches += times[i].dispatches, rest.total_ms += times[i].total_ms;
    times.resize(rows);
    times.push_back(rest);
  }
  fmt::print("{}", CompiledStep::format_profile(times));
}

// A distinct conv of ResNet50 (no bias, padding k / 2) and how many of the 53 convs have it.
struct ConvShape {
  std::string where;
  int64_t c, hw, o;
  int k, stride;
  int count;
  int64_t out_hw() const { return (hw + 2 * (k / 2) - k) / stride + 1; }
  double flops(int64_t n) const {
    return 2.0 * double(n) * double(o) * double(out_hw() * out_hw()) * double(c * k * k);
  }
};

std::vector<ConvShape> resnet50_conv_shapes(int64_t size) {
  std::vector<ConvShape> shapes;
  auto add = [&](const std::string& where, int64_t c, int64_t hw, int64_t o, int k, int stride) {
    for (ConvShape& s : shapes)
      if (s.c == c && s.hw == hw && s.o == o && s.k == k && s.stride == stride) return void(++s.count);
    shapes.push_back({where, c, hw, o, k, stride, 1});
  };
  add("conv1", 3, size, 64, 7, 2);
  int64_t hw = ((size + 6 - 7) / 2 + 1 + 2 - 3) / 2 + 1;  // after conv1 and the 3x3/2 max-pool
  int64_t in = 64;
  const std::array<std::array<int, 3>, 4> layers = {{{64, 3, 1}, {128, 4, 2}, {256, 6, 2}, {512, 3, 2}}};
  for (size_t l = 0; l < layers.size(); ++l) {
    auto [width, blocks, stride] = layers[l];
    for (int b = 0; b < blocks; ++b) {
      std::string where = fmt::format("layer{}.{}", l + 1, b == 0 ? "0" : "1+");
      int s = b == 0 ? stride : 1;
      add(where + ".conv1", in, hw, width, 1, 1);
      add(where + ".conv2", width, hw, width, 3, s);
      int64_t out_hw = (hw + 2 - 3) / s + 1;
      add(where + ".conv3", width, out_hw, 4 * width, 1, 1);
      if (b == 0) add(where + ".downsample", in, hw, 4 * width, 1, s);
      in = 4 * width;
      hw = out_hw;
    }
  }
  return shapes;
}

struct ConvTimes {
  double forward = 0, backward_data = 0, backward_weight = 0;  // median device ms
};

// One conv with its backward (data and weight), profiled: each part's device time is a median over repeats.
ConvTimes time_conv(const std::shared_ptr<Device>& dev, const ConvShape& s, int64_t batch, int repeats) {
  Graph g(dev, Graph::Mode::Capture, std::make_shared<ParameterStore>(3));
  Shape xs = {batch, s.c, s.hw, s.hw};
  Tensor x = g.constant("x", xs, random_data(numel(xs), 4), true);
  Tensor w = g.parameter("w", {s.o, s.c, s.k, s.k}, Init::uniform(-0.1, 0.1));
  Tensor y = conv2d(x, w, Tensor(), Conv2dOptions::square(s.stride, s.k / 2));
  g.backward_from(y, g.constant("dy", y.shape(), random_data(y.numel(), 5)));
  g.retain(g.grad(x));
  CompiledStep step = g.compile(true);
  step.run();  // warm-up
  std::vector<double> fwd, data, weight;
  for (int i = 0; i < repeats; ++i) {
    step.run();
    double f = 0, d = 0, wt = 0;
    for (const OpTime& t : step.profile()) {
      if (t.op == "conv2d")
        f += t.total_ms;
      else if (t.op.starts_with("conv2d_backward_data"))
        d += t.total_ms;
      else
        wt += t.total_ms;  // the weight kernel, its split-K reduction and any transpose
    }
    fwd.push_back(f), data.push_back(d), weight.push_back(wt);
  }
  return {median(fwd), median(data), median(weight)};
}

std::string find_torch_script(const Options& o) { return bench::find_script(o.torch_script, "bench_torch.py"); }

// Runs the PyTorch script (its progress goes to stderr, through); the last stdout line is a JSON object.
nlohmann::json run_torch(const Options& o) {
  const std::string script = find_torch_script(o);
  if (!std::filesystem::exists(script)) return {{"error", "script " + script + " not found (--torch-script)"}};
  return bench::run_json_command(fmt::format("'{}' '{}' resnet50 --batch {} --size {} --repeats {}{}",
                                             bench::find_python(o.python), script, o.batch, o.size, o.repeats,
                                             o.batch1 ? "" : " --no-batch1"));
}

void run_bench_resnet50(const Options& o) {
  if (o.repeats < 1) fail("bench resnet50: --repeats must be at least 1");
  if (o.batch < 2) fail("bench resnet50: --batch must be at least 2 (train-mode BN needs batch statistics)");
  if (o.size < 32) fail("bench resnet50: --size must be at least 32");
  std::shared_ptr<Device> dev = Device::open();
  fmt::print("device: {} (kernel profile {})\n", dev->profile().name, to_string(dev->profile().kernel_profile));
  fmt::print("model: torchvision resnet50, batch {}, {}x{}, 1000 classes; medians of {} runs after a warm-up\n",
             o.batch, o.size, o.size, o.repeats);
  fmt::print("load average at start: {:.2f}\n", load_average());

  auto store = std::make_shared<ParameterStore>(7);
  double forward_ms = 0, step_ms = 0, forward_b1_ms = 0;
  {
    fmt::print("vkpose: eval forward, batch {} (BN folded) ...\n", o.batch);
    std::fflush(stdout);
    Built b = build(dev, store, o.batch, o.size, false);
    CompiledStep step = b.graph->compile();
    upload(step, b);
    forward_ms = median_ms(o.repeats, [&] { step.run(); });
    fmt::print("vkpose forward:       {:9.1f} ms  ({} dispatches; first run {:.0f} ms)\n", forward_ms,
               step.stats().nodes, bench::first_run_ms());
  }
  if (o.batch1) {
    auto store1 = std::make_shared<ParameterStore>(7);
    Built b = build(dev, store1, 1, o.size, false);
    CompiledStep step = b.graph->compile();
    upload(step, b);
    forward_b1_ms = median_ms(o.repeats, [&] { step.run(); });
    fmt::print("vkpose forward b1:    {:9.1f} ms  ({} dispatches; first run {:.0f} ms)\n", forward_b1_ms,
               step.stats().nodes, bench::first_run_ms());
  }
  {
    fmt::print("vkpose: training step, batch {} (forward, MSE, backward, Adam) ...\n", o.batch);
    std::fflush(stdout);
    auto train_store = std::make_shared<ParameterStore>(7);
    Built b = build(dev, train_store, o.batch, o.size, true);
    Adam adam(*b.graph, {.lr = 1e-4});
    CompiledStep step = b.graph->compile();
    upload(step, b);
    step_ms = median_ms(o.repeats, [&] { step.run(); });
    fmt::print(
        "vkpose training step: {:9.1f} ms  ({} dispatches, {} barriers, arena {:.0f} MiB; first run {:.0f} ms), "
        "loss {:.4f}\n",
        step_ms, step.stats().nodes, step.stats().barriers, double(step.stats().arena_bytes) / (1 << 20),
        bench::first_run_ms(), step.read_scalar(b.loss));
  }
  fmt::print("load average after vkpose timings: {:.2f}\n", load_average());

  nlohmann::json torch;
  if (o.torch) {
    fmt::print("pytorch: {} ...\n", find_torch_script(o));
    std::fflush(stdout);
    torch = run_torch(o);
    if (torch.contains("error")) {
      fmt::print("pytorch: not measured: {}\n", torch["error"].get<std::string>());
    } else {
      fmt::print("pytorch {} ({} threads; BLAS {}):\n", torch.value("torch", "?"), torch.value("threads", 0),
                 torch.value("blas", "?"));
      auto row = [&](const char* what, const char* key, double ours) {
        if (!torch.contains(key) || ours <= 0) return;
        double theirs = torch[key].get<double>();
        fmt::print("  {:<22} pytorch {:9.1f} ms  vkpose {:9.1f} ms  vkpose / pytorch = {:.2f}x\n", what, theirs, ours,
                   ours / theirs);
      };
      row("forward", "forward_ms", forward_ms);
      row("forward batch 1", "forward_b1_ms", forward_b1_ms);
      row("training step", "step_ms", step_ms);
    }
    fmt::print("load average after pytorch: {:.2f}\n", load_average());
  }

  if (o.profile) {
    {
      Built b = build(dev, store, o.batch, o.size, false);
      CompiledStep step = b.graph->compile(true);
      upload(step, b);
      print_profile(fmt::format("forward profile, batch {}", o.batch), step);
    }
    {
      auto train_store = std::make_shared<ParameterStore>(7);
      Built b = build(dev, train_store, o.batch, o.size, true);
      Adam adam(*b.graph, {.lr = 1e-4});
      CompiledStep step = b.graph->compile(true);
      upload(step, b);
      print_profile(fmt::format("training step profile, batch {}", o.batch), step, 16);
    }
  }

  if (o.conv_shapes) {
    fmt::print(
        "\nconv2d per distinct ResNet50 shape, batch {} (device time, median of {}; GFLOP/s = 2 N O OH OW C K K "
        "/ time)\n",
        o.batch, o.repeats);
    fmt::print("{:<22} {:>5} {:>8} {:>6} {:>6} | {:>8} {:>7} | {:>8} {:>7} | {:>8} {:>7}\n", "first at", "count",
               "C->O", "k/s", "HxW", "fwd ms", "GFLOP/s", "bwd-d ms", "GFLOP/s", "bwd-w ms", "GFLOP/s");
    double total[3] = {0, 0, 0}, flops_total = 0;
    for (const ConvShape& s : resnet50_conv_shapes(o.size)) {
      ConvTimes t = time_conv(dev, s, o.batch, o.repeats);
      double gf = s.flops(o.batch) / 1e6;  // per ms -> GFLOP/s
      fmt::print("{:<22} {:>5} {:>8} {:>6} {:>6} | {:>8.2f} {:>7.1f} | {:>8.2f} {:>7.1f} | {:>8.2f} {:>7.1f}\n",
                 s.where, s.count, fmt::format("{}->{}", s.c, s.o), fmt::format("{}/{}", s.k, s.stride),
                 fmt::format("{}", s.hw), t.forward, gf / t.forward, t.backward_data, gf / t.backward_data,
                 t.backward_weight, gf / t.backward_weight);
      std::fflush(stdout);
      total[0] += s.count * t.forward, total[1] += s.count * t.backward_data, total[2] += s.count * t.backward_weight;
      flops_total += s.count * s.flops(o.batch);
    }
    fmt::print(
        "all 53 convs (count-weighted): fwd {:.0f} ms ({:.1f} GFLOP/s), bwd data {:.0f} ms, bwd weight {:.0f} ms; "
        "{:.1f} GFLOP per pass\n",
        total[0], flops_total / (total[0] * 1e6), total[1], total[2], flops_total / 1e9);
    fmt::print("(conv1's backward data is never computed in the model: the image needs no gradient)\n");
  }
  fmt::print("load average at end: {:.2f}\n", load_average());
}

}  // namespace

void register_bench_resnet50(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("resnet50", "ResNet50 forward / training step ms, conv GFLOP/s, PyTorch ratio");
  static Options options;
  cmd->add_option("--batch", options.batch, "Batch size of the forward and the training step (default 4)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--size", options.size, "Input height and width (default 224)")->check(CLI::PositiveNumber);
  cmd->add_option("--repeats", options.repeats, "Timed runs after one warm-up; the median is shown (default 3)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("!--no-torch", options.torch, "Skip the PyTorch comparison");
  cmd->add_flag("!--no-batch1", options.batch1, "Skip the batch-1 forward");
  cmd->add_flag("!--no-conv-shapes", options.conv_shapes, "Skip the per-shape conv2d GFLOP/s table");
  cmd->add_flag("!--no-profile", options.profile, "Skip the per-op device-time tables");
  cmd->add_option("--torch-script", options.torch_script, "The PyTorch side")
      ->default_str(bench::script_default("bench_torch.py"));
  cmd->add_option("--python", options.python,
                  "Python interpreter with torch (default: VKPOSE_PYTHON, /usr/bin/python3)");
  cmd->callback([] { run_bench_resnet50(options); });
}

}  // namespace vkp::cli
