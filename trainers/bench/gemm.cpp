// `vkpose bench gemm`: GEMM throughput per shape through compiled graphs, the per-dispatch overhead, and
// OpenBLAS on the same cores as the yardstick when the build found it.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "layers/ops/matmul.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bench/support.h"

#ifdef VKPOSE_HAVE_OPENBLAS
#include <cblas.h>
#endif

namespace vkp::cli {

namespace {

using bench::median;
using bench::median_ms;
using bench::random_data;

struct GemmShape {
  std::string label;
  int64_t batch, m, n, k;
  double flops() const { return 2.0 * double(batch) * double(m) * double(n) * double(k); }
};

// How the operands are stored: A B, A^T B (a weight gradient: A stored [K, M]) or A B^T (an input gradient, and
// every linear layer's forward: B stored [N, K]).
struct Layout {
  const char* name;
  bool ta, tb;
};
const Layout kLayouts[] = {{"A B", false, false}, {"A^T B", true, false}, {"A B^T", false, true}};

struct GemmResult {
  double ms = 0;
  double first_ms = 0;   // the first run, with the kernel's compilation
  double max_error = 0;  // sampled outputs against a float64 dot product, relative to 1 + |reference|
};

GemmResult time_gemm(const std::shared_ptr<Device>& dev, const GemmShape& s, const Layout& l, int repeats) {
  Graph g(dev, Graph::Mode::Capture);
  auto shape = [&](int64_t rows, int64_t cols) { return s.batch > 1 ? Shape{s.batch, rows, cols} : Shape{rows, cols}; };
  Shape sa = l.ta ? shape(s.k, s.m) : shape(s.m, s.k);
  Shape sb = l.tb ? shape(s.n, s.k) : shape(s.k, s.n);
  Tensor a = g.input("a", sa), b = g.input("b", sb);
  Tensor c = matmul(a, b, l.ta, l.tb);
  g.retain(c);
  CompiledStep step = g.compile();
  std::vector<float> ha = random_data(numel(sa), 1), hb = random_data(numel(sb), 2);
  step.upload(a, ha);
  step.upload(b, hb);
  GemmResult r;
  r.ms = median_ms(repeats, [&] { step.run(); });
  r.first_ms = bench::first_run_ms();
  std::vector<float> hc = step.read(c);
  Rng pick(3, "sample");
  for (int i = 0; i < 64; ++i) {
    int64_t bi = int64_t(pick.below(uint64_t(s.batch))), m = int64_t(pick.below(uint64_t(s.m)));
    int64_t n = int64_t(pick.below(uint64_t(s.n)));
    double want = 0;
    for (int64_t k = 0; k < s.k; ++k) {
      size_t ai = size_t(bi * s.m * s.k + (l.ta ? k * s.m + m : m * s.k + k));
      size_t bj = size_t(bi * s.k * s.n + (l.tb ? n * s.k + k : k * s.n + n));
      want += double(ha[ai]) * double(hb[bj]);
    }
    double got = hc[size_t((bi * s.m + m) * s.n + n)];
    r.max_error = std::max(r.max_error, std::abs(got - want) / (1.0 + std::abs(want)));
  }
  return r;
}

// A step of `count` independent 8x8x8 GEMMs: its time over `count` is what one small dispatch costs.
double dispatch_overhead_us(const std::shared_ptr<Device>& dev, int repeats, int count = 100) {
  Graph g(dev, Graph::Mode::Capture);
  Tensor a = g.input("a", {8, 8}), b = g.input("b", {8, 8});
  for (int i = 0; i < count; ++i) g.retain(matmul(a, b));
  CompiledStep step = g.compile();
  step.upload(a, random_data(64, 1));
  step.upload(b, random_data(64, 2));
  return median_ms(repeats, [&] { step.run(); }) * 1e3 / count;
}

#ifdef VKPOSE_HAVE_OPENBLAS
double openblas_ms(int64_t size, int repeats) {
  openblas_set_num_threads(2);
  std::vector<float> a = random_data(size * size, 1), b = random_data(size * size, 2), c(size_t(size * size));
  int n = int(size);
  return median_ms(repeats, [&] {
    cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, n, n, n, 1.0f, a.data(), n, b.data(), n, 0.0f, c.data(), n);
  });
}
#endif

struct Options {
  std::vector<int64_t> sizes = {256, 512, 1024, 2048};
  int repeats = 5;
  std::string kernel = "auto";
  bool vit = true;
  bool transposed = true;
};

void run_bench_gemm(const Options& o) {
  if (o.repeats < 1) fail("bench gemm: --repeats must be at least 1");
  // The variant follows the device's kernel profile, read when the device opens.
  if (o.kernel != "auto") setenv("VKPOSE_KERNEL_PROFILE", o.kernel.c_str(), 1);
  std::shared_ptr<Device> dev = Device::open();
  fmt::print("device: {} (kernel profile {})\n", dev->profile().name, to_string(dev->profile().kernel_profile));

  std::vector<GemmShape> shapes;
  for (int64_t s : o.sizes) shapes.push_back({fmt::format("{0}x{0}x{0}", s), 1, s, s, s});
  if (o.vit) {
    shapes.push_back({"vit qkv 197x384 * 384x1152", 1, 197, 1152, 384});
    shapes.push_back({"vit mlp2 197x1152 * 1152x384", 1, 197, 384, 1152});
    shapes.push_back({"vit proj 197x384 * 384x384", 1, 197, 384, 384});
    shapes.push_back({"vit attn 6x[197x64 * 64x197]", 6, 197, 197, 64});
    shapes.push_back({"vit attn 6x[197x197 * 197x64]", 6, 197, 64, 197});
  }
  std::vector<Layout> layouts;
  for (const Layout& l : kLayouts)
    if (o.transposed || (!l.ta && !l.tb)) layouts.push_back(l);
  fmt::print("{:<32} {:<6} {:>10} {:>10} {:>8} {:>10} {:>9}\n", "shape (M x K * K x N)", "layout", "median ms",
             "GFLOP/s", "vs A B", "max err", "first ms");
  double gemm_1024_ms = 0;
  for (const GemmShape& s : shapes) {
    double plain_ms = 0;
    for (const Layout& l : layouts) {
      GemmResult r = time_gemm(dev, s, l, o.repeats);
      if (!l.ta && !l.tb) plain_ms = r.ms;
      fmt::print("{:<32} {:<6} {:>10.3f} {:>10.2f} {:>7.2f}x {:>10.1e} {:>9.0f}\n", s.label, l.name, r.ms,
                 s.flops() / (r.ms * 1e6), r.ms / plain_ms, r.max_error, r.first_ms);
      if (s.batch == 1 && s.m == 1024 && s.n == 1024 && s.k == 1024 && !l.ta && !l.tb) gemm_1024_ms = r.ms;
    }
  }
  fmt::print("dispatch overhead: {:.1f} us per dispatch (median step of 100 tiny GEMMs / 100)\n",
             dispatch_overhead_us(dev, o.repeats));
#ifdef VKPOSE_HAVE_OPENBLAS
  double blas = openblas_ms(1024, o.repeats);
  double blas_gflops = 2.0 * 1024.0 * 1024.0 * 1024.0 / (blas * 1e6);
  fmt::print("openblas sgemm 1024^3, 2 threads: {:.3f} ms, {:.2f} GFLOP/s", blas, blas_gflops);
  if (gemm_1024_ms > 0) fmt::print("; vkpose reaches {:.1f}% of it", 100.0 * blas / gemm_1024_ms);
  fmt::print("\n");
#endif
}

}  // namespace

void register_bench_gemm(CLI::App& bench) {
  auto* gemm = bench.add_subcommand("gemm", "GEMM GFLOP/s for square sizes and ViT-384 block shapes");
  static Options options;
  gemm->add_option("--sizes", options.sizes, "Square sizes (M = N = K)")->delimiter(',')->check(CLI::PositiveNumber);
  gemm->add_option("--repeats", options.repeats, "Timed runs per shape (after one warm-up); the median is shown")
      ->check(CLI::PositiveNumber);
  gemm->add_option("--kernel", options.kernel, "Kernel variant: auto (from the device), cpu or gpu")
      ->check(CLI::IsMember({"auto", "cpu", "gpu"}));
  gemm->add_flag("!--no-vit", options.vit, "Skip the ViT-384 block shapes");
  gemm->add_flag("!--no-transposed", options.transposed,
                 "Only A B, not A^T B and A B^T (the weight and input gradients of a linear layer)");
  gemm->callback([] { run_bench_gemm(options); });
}

}  // namespace vkp::cli
