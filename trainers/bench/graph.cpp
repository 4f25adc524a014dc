// `vkpose bench graph`: the pixel-graph layer of PoseLecTr (cosine adjacency -> rescaled normalized Laplacian ->
// Legendre convolution) at the real node counts (14 x 14 and 28 x 28), forward and forward + backward, with the device
// time per op; and the fused Laplacian kernels and basis backward against the same computations composed from existing
// ops with autograd.
#include "layers/ops/graph.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <string>
#include <vector>

#include "layers/graph_conv.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/matmul.h"
#include "layers/ops/reduce.h"
#include "layers/ops/shape.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bench/support.h"

namespace vkp::cli {

namespace {

using bench::random_data;

struct Options {
  std::vector<int64_t> nodes = {196, 784};
  int64_t batch = 1, channels = 64;
  int order = 3;
  int repeats = 5;
  bool detail = false;  // per-op tables of the fused-vs-composed comparisons too
};

// The median wall time of `repeats` runs after a warm-up. With `fastest`, the fastest device time of each op over the
// runs (a profiled step): on a shared machine the minimum is the closest to the op's own cost.
double median_ms(int repeats, CompiledStep& step, std::vector<OpTime>* fastest = nullptr) {
  step.run();  // warm-up: pipeline creation, first touch of memory
  std::vector<double> ms;
  for (int i = 0; i < repeats; ++i) {
    auto t0 = std::chrono::steady_clock::now();
    step.run();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    if (!fastest) continue;
    std::vector<OpTime> times = step.profile();
    for (const OpTime& t : times) {
      auto it = std::find_if(fastest->begin(), fastest->end(), [&](const OpTime& f) { return f.op == t.op; });
      if (it == fastest->end())
        fastest->push_back(t);
      else
        it->total_ms = std::min(it->total_ms, t.total_ms);
    }
  }
  if (fastest)
    std::sort(fastest->begin(), fastest->end(),
              [](const OpTime& a, const OpTime& b) { return a.total_ms > b.total_ms; });
  std::sort(ms.begin(), ms.end());
  size_t h = ms.size() / 2;
  return ms.size() % 2 ? ms[h] : 0.5 * (ms[h - 1] + ms[h]);
}

// The layer on features x [B, N, C] (the signal is x too); with `train`, the backward into x and the parameters.
void bench_layer(const std::shared_ptr<Device>& dev, const Options& o, int64_t n, bool train) {
  Graph g(dev, Graph::Mode::Capture);
  Shape xs = {o.batch, n, o.channels};
  Tensor x = g.input("x", xs);
  if (train) g.info(x).requires_grad = true;
  GraphPolyConv conv(g, "gconv", o.channels, o.channels, o.order, GraphPolynomial::Legendre);
  Tensor y = conv(GraphPolyConv::feature_laplacian(x), x);
  if (train)  // seeded with a fixed output gradient, so no loss op joins the profile
    g.backward_from(y, g.constant("seed", y.shape(), random_data(y.numel(), 2)));
  else
    g.retain(y);
  CompiledStep step = g.compile(true);
  step.upload(x, random_data(numel(xs), 1));
  std::vector<OpTime> fastest;
  double ms = median_ms(o.repeats, step, &fastest);
  fmt::print(
      "N = {} ({}), B = {}, C = {}, K = {}: {} median {:.2f} ms wall, {} dispatches; fastest device time per op:\n", n,
      n == 196   ? "14x14"
      : n == 784 ? "28x28"
                 : "nodes",
      o.batch, o.channels, o.order, train ? "forward + backward" : "forward", ms, step.stats().nodes);
  fmt::print("{}", CompiledStep::format_profile(fastest));
}

// L~ of A [B, N, N] (positive entries) and its backward, by the fused kernels or composed from sum / mul / scale. The
// composition stands in a scale for d^-1/2 (no elementwise rsqrt exists; on B N values it costs a dispatch, as rsqrt
// would), so its timing is that of a composition and its values are not a Laplacian.
double laplacian_step_ms(const std::shared_ptr<Device>& dev, const Options& o, int64_t n, bool fused) {
  Graph g(dev, Graph::Mode::Capture);
  Shape as = {o.batch, n, n};
  Tensor a = g.input("a", as);
  g.info(a).requires_grad = true;
  Tensor lt;
  if (fused) {
    lt = rescaled_normalized_laplacian(a, 2.0f);
  } else {
    Tensor r = scale(sum(a, {-1}, true), 1.0f);              // [B, N, 1], stands in for d^-1/2
    Tensor s = mul(mul(a, r), reshape(r, {o.batch, 1, n}));  // D^-1/2 A D^-1/2
    lt = scale(s, -1.0f);                                    // L~ = (2 / 2 - 1) I - S at lambda_max = 2
  }
  g.backward_from(lt, g.constant("seed", as, random_data(numel(as), 3)));
  g.retain(g.grad(a));
  CompiledStep step = g.compile(true);
  step.upload(a, random_data(numel(as), 2, 0.05, 1.0));
  std::vector<OpTime> fastest;
  double ms = median_ms(o.repeats, step, &fastest);
  if (o.detail) fmt::print("{}", CompiledStep::format_profile(fastest));
  return ms;
}

// The stacked Legendre basis [P_0 X | .. | P_K X] of x [B, N, C] over L~ and its backward into both, by
// graph_poly_basis (one backward rule for the recurrence) or composed from matmul / scale / add / concat with
// autograd.
double basis_step_ms(const std::shared_ptr<Device>& dev, const Options& o, int64_t n, bool fused) {
  Graph g(dev, Graph::Mode::Capture);
  Shape ls = {o.batch, n, n}, xs = {o.batch, n, o.channels};
  Tensor lt = g.input("lt", ls), x = g.input("x", xs);
  g.info(lt).requires_grad = true;
  g.info(x).requires_grad = true;
  Tensor stacked;
  if (fused) {
    stacked = graph_poly_basis(lt, x, o.order, GraphPolynomial::Legendre);
  } else {
    std::vector<Tensor> p = {x};
    if (o.order >= 1) p.push_back(matmul(lt, x));
    for (int k = 1; k < o.order; ++k)
      p.push_back(add(scale(matmul(lt, p[size_t(k)]), float(2 * k + 1) / float(k + 1)),
                      scale(p[size_t(k) - 1], -float(k) / float(k + 1))));
    stacked = concat(p, -1);
  }
  g.backward_from(stacked, g.constant("seed", stacked.shape(), random_data(stacked.numel(), 3)));
  g.retain(g.grad(lt));
  g.retain(g.grad(x));
  CompiledStep step = g.compile(true);
  step.upload(lt, random_data(numel(ls), 4, -0.05, 0.05));
  step.upload(x, random_data(numel(xs), 5));
  std::vector<OpTime> fastest;
  double ms = median_ms(o.repeats, step, &fastest);
  if (o.detail) fmt::print("{}", CompiledStep::format_profile(fastest));
  return ms;
}

void run_bench_graph(const Options& o) {
  if (o.repeats < 1) fail("bench graph: --repeats must be at least 1");
  if (o.batch < 1 || o.channels < 1 || o.order < 0)
    fail("bench graph: --batch and --channels must be positive, --order >= 0");
  std::shared_ptr<Device> dev = Device::open();
  fmt::print("device: {} (kernel profile {})\n", dev->profile().name, to_string(dev->profile().kernel_profile));
  for (int64_t n : o.nodes) {
    if (n < 1) fail("bench graph: --nodes must be positive, is {}", n);
    bench_layer(dev, o, n, false);
    bench_layer(dev, o, n, true);
    double fused = laplacian_step_ms(dev, o, n, true), composed = laplacian_step_ms(dev, o, n, false);
    fmt::print(
        "rescaled Laplacian forward + backward, N = {}: fused {:.3f} ms, composed from elementwise ops {:.3f} ms\n", n,
        fused, composed);
    double basis = basis_step_ms(dev, o, n, true), basis_composed = basis_step_ms(dev, o, n, false);
    fmt::print(
        "Legendre basis K = {} forward + backward, N = {}: graph_poly_basis {:.3f} ms, composed with autograd "
        "{:.3f} ms\n\n",
        o.order, n, basis, basis_composed);
  }
}

}  // namespace

void register_bench_graph(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("graph", "PoseLecTr pixel-graph layer (adjacency, Laplacian, Legendre conv)");
  static Options options;
  cmd->add_option("--nodes", options.nodes, "Node counts N (196 = 14x14, 784 = 28x28)")
      ->delimiter(',')
      ->check(CLI::PositiveNumber);
  cmd->add_option("--batch", options.batch, "Graphs per step")->check(CLI::PositiveNumber);
  cmd->add_option("--channels", options.channels, "Feature channels C (in = out)")->check(CLI::PositiveNumber);
  cmd->add_option("--order", options.order, "Polynomial order K")->check(CLI::PositiveNumber);
  cmd->add_option("--repeats", options.repeats, "Timed runs (after one warm-up); the median is shown")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--detail", options.detail, "Also print the per-op tables of the fused-vs-composed comparisons");
  cmd->callback([] { run_bench_graph(options); });
}

}  // namespace vkp::cli
