// `vkpose bench stpose-encoder`: STPose's deformable encoder with and without token sparsification (TAS) at the
// paper's size (PoET's 640x480 frames at strides 8..64, hidden 256, 6 layers, FFN 1024, 8 heads, 4 points) and the
// default k = 10%: the encoder as a compiled step on random features, forward and forward + backward, median of
// repeats after a warm-up. With TAS each layer's deformable self-attention and FFN run on the kept tokens only; the
// scoring network, gather and merge are its cost.
#include "models/stpose.h"

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "layers/ops/eltwise.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/step.h"
#include "trainers/bench/support.h"

namespace vkp::cli {

namespace {

struct Options {
  int width = 640, height = 480;
  int batch = 1;
  int layers = 6;
  int64_t hidden = 256, ffn = 1024, heads = 8, points = 4;
  double keep_ratio = 0.1;
  bool ecn = true;
  int repeats = 3;
};

// Levels of a W x H image at strides 8, 16, 32 (ResNet50, rounding up as its stride-2 convolutions do) and 64 (the
// extra 3x3 stride-2 conv).
std::vector<SpatialShape> levels_of(int width, int height) {
  std::vector<SpatialShape> shapes;
  int64_t h = (int64_t(height) + 7) / 8, w = (int64_t(width) + 7) / 8;
  for (int l = 0; l < 4; ++l) {
    shapes.push_back({h, w});
    h = (h + 1) / 2, w = (w + 1) / 2;
  }
  return shapes;
}

double time_encoder(const std::shared_ptr<Device>& dev, const Options& o, bool tas, bool backward, int64_t* kept) {
  STPoseConfig c;
  c.hidden = o.hidden, c.ffn = o.ffn, c.heads = o.heads, c.points = o.points, c.encoder_layers = o.layers;
  c.tas = tas, c.ecn = o.ecn, c.keep_ratio = o.keep_ratio, c.dropout = 0.0f;
  const std::vector<SpatialShape> shapes = levels_of(o.width, o.height);
  const int64_t s = total_spatial_size(shapes), n = o.batch;
  Graph g(dev, Graph::Mode::Capture);
  g.training = backward;
  Tensor src = g.constant("src", {n, s, c.hidden}, bench::random_data(n * s * c.hidden, 1), backward);
  Tensor pos = g.constant("pos", {n, s, c.hidden}, bench::random_data(n * s * c.hidden, 2));
  Tensor memory = build_stpose_encoder(g, src, pos, shapes, c, kept);
  if (backward) {
    g.backward_from(memory, g.constant("grad_memory", memory.shape(), bench::random_data(memory.numel(), 3)));
    g.retain(g.grad(src));
  } else {
    g.retain(memory);
  }
  CompiledStep step = g.compile(false);
  return bench::median_ms(o.repeats, [&] { step.run(); });
}

void run(const Options& o) {
  if (o.repeats < 1) fail("bench stpose-encoder: --repeats must be at least 1");
  if (!(o.keep_ratio > 0 && o.keep_ratio <= 1))
    fail("bench stpose-encoder: --keep-ratio {} must be in (0, 1]", o.keep_ratio);
  std::shared_ptr<Device> dev = Device::open();
  const std::vector<SpatialShape> shapes = levels_of(o.width, o.height);
  fmt::print("device: {}; load average {:.2f}\n", dev->profile().name, bench::load_average());
  fmt::print("STPose encoder: {}x{} image -> levels", o.width, o.height);
  for (const SpatialShape& l : shapes) fmt::print(" {}x{}", l.w, l.h);
  fmt::print(
      " (S = {}), batch {}, {} layers, hidden {}, FFN {}, {} heads, {} points, ECN {}; median of {} after a warm-up\n",
      total_spatial_size(shapes), o.batch, o.layers, o.hidden, o.ffn, o.heads, o.points, o.ecn ? "on" : "off",
      o.repeats);
  fmt::print("{:<22} {:>14} {:>14} {:>10}\n", "step", "dense ms", "TAS ms", "TAS/dense");
  for (bool backward : {false, true}) {
    int64_t kept_dense = 0, kept_tas = 0;
    const double dense = time_encoder(dev, o, false, backward, &kept_dense);
    const double sparse = time_encoder(dev, o, true, backward, &kept_tas);
    fmt::print("{:<22} {:>14.1f} {:>14.1f} {:>10.3f}   (tokens updated per layer: {} vs {}, k = {:g})\n",
               backward ? "forward + backward" : "forward", dense, sparse, sparse / dense, kept_dense, kept_tas,
               o.keep_ratio);
    std::fflush(stdout);
  }
}

}  // namespace

void register_bench_stpose_encoder(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("stpose-encoder", "STPose's deformable encoder with and without TAS (paper size)");
  static Options o;
  cmd->add_option("--width", o.width, "Image width in pixels")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--height", o.height, "Image height in pixels")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--batch", o.batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--layers", o.layers, "Encoder layers")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--hidden", o.hidden, "Hidden width")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--ffn", o.ffn, "Feed-forward width")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--heads", o.heads, "Attention heads")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--points", o.points, "Sampling points per level and head")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--keep-ratio", o.keep_ratio, "TAS's k")->capture_default_str()->check(CLI::Range(1e-6, 1.0));
  cmd->add_option("--repeats", o.repeats, "Timed runs after one warm-up")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->callback([] { run(o); });
}

}  // namespace vkp::cli
