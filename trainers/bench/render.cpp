// `vkpose bench render`: renders per second of the compute renderer at 112x112 (zoomed crops, as RMTrack renders)
// and 640x480 (full frames), batch 1 and 16, for a generated ~20k-triangle bumpy sphere and a BOP-sized scan-like
// mesh; and Vulkan's own graphics pipeline drawing the same views on the same device, as the yardstick.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <string>
#include <vector>

#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "render/graphics_raster.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bench/support.h"

namespace vkp::cli {

namespace {

using bench::median;
using bench::process_cpu_ms;

struct Medians {
  double wall_ms = 0;
  double cpu_ms = 0;  // CPU time of all of the process's threads (lavapipe's workers), steadier on a busy machine
};

template <typename Fn>
Medians median_ms(int repeats, Fn&& fn) {
  const auto first = std::chrono::steady_clock::now();
  fn();  // warm-up: pipeline creation, first touch of memory
  bench::first_run_ms() = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - first).count();
  std::vector<double> wall, cpu;
  for (int i = 0; i < repeats; ++i) {
    double c0 = process_cpu_ms();
    auto t0 = std::chrono::steady_clock::now();
    fn();
    wall.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    cpu.push_back(process_cpu_ms() - c0);
  }
  return {median(wall), median(cpu)};
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string one, five, fifteen;
  in >> one >> five >> fifteen;
  return one.empty() ? "n/a" : one + " " + five + " " + fifteen;
}

const CameraIntrinsics kCamera{572.4114, 573.57043, 325.2611, 242.04899};  // LINEMOD's, 640x480

struct Scene {
  std::string label;
  Mesh mesh;
};

// Random views of a mesh centred at the origin, 500-800 mm away; for crops, a square window 1.25x the object's
// projected diameter around its projected centre.
std::vector<RenderItem> views(const Mesh& mesh, int count, bool crop, uint64_t seed) {
  Rng rng(seed, "bench_render");
  double center[3], radius = 0;
  mesh.bounding_center(center);
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    double d2 = 0;
    for (int a = 0; a < 3; ++a)
      d2 += (mesh.positions[3 * v + size_t(a)] - center[a]) * (mesh.positions[3 * v + size_t(a)] - center[a]);
    radius = std::max(radius, std::sqrt(d2));
  }
  std::vector<RenderItem> items;
  for (int i = 0; i < count; ++i) {
    double ax = rng.normal(), ay = rng.normal(), az = rng.normal(), th = rng.uniform(0, M_PI);
    double len = std::sqrt(ax * ax + ay * ay + az * az);
    ax *= th / len, ay *= th / len, az *= th / len;
    double x = ax / (th > 0 ? th : 1), y = ay / (th > 0 ? th : 1), z = az / (th > 0 ? th : 1);
    double c = std::cos(th), s = std::sin(th), C = 1 - c;
    std::array<double, 9> r = {c + x * x * C,     x * y * C - z * s, x * z * C + y * s,
                               y * x * C + z * s, c + y * y * C,     y * z * C - x * s,
                               z * x * C - y * s, z * y * C + x * s, c + z * z * C};
    std::array<double, 3> t = {rng.uniform(-80, 80), rng.uniform(-60, 60), rng.uniform(500, 800)};
    RenderItem it;
    it.pose = make_pose(r, t);
    it.intrinsics = kCamera;
    if (crop) {
      double u = kCamera.fx * t[0] / t[2] + kCamera.cx, v = kCamera.fy * t[1] / t[2] + kCamera.cy;
      double size = 1.25 * 2 * radius * kCamera.fx / t[2];
      it.crop = CropWindow{u - size / 2, v - size / 2, size, size};
    }
    items.push_back(it);
  }
  return items;
}

struct Timing {
  Medians ms;
  double first_ms = 0;  // the first run, with the kernels' compilation
  double coverage = 0;  // fraction of output pixels covered, averaged over the batch
};

// What the step differentiates: nothing, or a loss on the antialiased mask, rgb and depth with respect to the
// poses (render/renderer.h's gradient), as a render-and-compare refinement does, or also the per-vertex colours.
enum class Gradient { None, Poses, PosesAndColours };

Timing time_compute(const std::shared_ptr<Device>& dev, const Mesh& mesh, const std::vector<RenderItem>& items,
                    int size_w, int size_h, const RenderSettings& settings, int repeats, bool profile,
                    Gradient gradient = Gradient::None) {
  const bool backward = gradient != Gradient::None;
  MeshLibrary lib;
  lib.add(mesh);
  Graph g(dev);
  MeshTensors meshes = lib.to_graph(g);
  if (gradient == Gradient::PosesAndColours)
    meshes.colors = g.parameter("colours", {meshes.vertex_count, 3}, Init::from(lib.vertex_colors(settings.default_color)));
  const int64_t B = int64_t(items.size());
  const bool crop = items[0].crop.has_value();
  Tensor ids = g.input("mesh_ids", {B}, DType::I32), poses = g.input("poses", {B, 3, 4}), k = g.input("k", {B, 4});
  Tensor crops = crop ? g.input("crops", {B, 4}) : Tensor();
  Tensor rendered_poses = poses;
  if (backward) rendered_poses = add(poses, g.parameter("pose_offsets", {B, 3, 4}, Init::zeros()));
  RenderTensors out = render(meshes, ids, rendered_poses, k, crops, size_w, size_h, settings);
  g.retain(out.mask);
  if (backward) g.backward(add(add(mean(out.rgb), mean(out.mask)), scale(mean(out.depth), 1e-3f)));
  CompiledStep step = g.compile(profile);
  std::vector<float> pose_data, k_data, crop_data;
  for (const RenderItem& it : items) {
    for (double v : it.pose) pose_data.push_back(float(v));
    k_data.insert(k_data.end(),
                  {float(it.intrinsics.fx), float(it.intrinsics.fy), float(it.intrinsics.cx), float(it.intrinsics.cy)});
    if (crop)
      crop_data.insert(crop_data.end(),
                       {float(it.crop->x0), float(it.crop->y0), float(it.crop->width), float(it.crop->height)});
  }
  step.upload_int(ids, std::vector<int32_t>(size_t(B), 0));
  step.upload(k, k_data);
  if (crop) step.upload(crops, crop_data);
  // Fresh poses every run, as in training (the upload is part of the timed step).
  Timing t;
  t.ms = median_ms(repeats, [&] {
    step.upload(poses, pose_data);
    step.run();
  });
  t.first_ms = bench::first_run_ms();
  if (profile) fmt::print("{}", CompiledStep::format_profile(step.profile()));
  std::vector<float> mask = step.read(out.mask);
  for (float m : mask) t.coverage += m;
  t.coverage /= double(mask.size());
  return t;
}

struct Options {
  int repeats = 7;
  bool graphics = true;
  bool bop = true;
  std::string mesh;  // an extra real mesh file
  bool profile = false;
  std::vector<int> sizes = {112, 640};
  std::vector<int> batches = {1, 16};
  bool backward = false;
};

void run_bench_render(const Options& o) {
  if (o.repeats < 1) fail("bench render: --repeats must be at least 1");
  auto dev = Device::open();
  fmt::print("device: {}; load average {}\n", dev->profile().name, load_average());
  std::vector<Scene> scenes;
  scenes.push_back({"sphere 20k", make_bumpy_sphere(5, 60, 0.12, 1)});
  if (o.bop) {
    // BOP-sized scan: 82k triangles, elongated (like LINEMOD's driller or T-LESS parts), ~190 mm long.
    Mesh scan = make_bumpy_sphere(6, 95, 0.08, 2);
    for (size_t v = 0; v < scan.vertex_count(); ++v)
      scan.positions[3 * v + 1] *= 0.55f, scan.positions[3 * v + 2] *= 0.4f;
    scan.name = "bop-like scan";
    scenes.push_back({"bop-like 82k", std::move(scan)});
  }
  if (!o.mesh.empty()) scenes.push_back({o.mesh, load_mesh(o.mesh)});
  RenderSettings settings;
  for (const Scene& scene : scenes)
    fmt::print("{}: {} triangles, {} vertices\n", scene.label, scene.mesh.triangle_count(), scene.mesh.vertex_count());
  fmt::print("{:<14} {:>9} {:>5} {:>9} {:>9} {:>9} {:>12} {:>16} {:>8} {:>9}\n", "mesh", "size", "batch", "wall ms",
             "cpu ms/r", "renders/s", "graphics r/s", "speed-up wall/cpu", "covered", "first ms");
  for (const Scene& scene : scenes)
    for (int size : o.sizes)
      for (int batch : o.batches) {
        int w = size, h = size == 112 ? 112 : 480;
        std::vector<RenderItem> items = views(scene.mesh, batch, size == 112, 7);
        Timing c = time_compute(dev, scene.mesh, items, w, h, settings, o.repeats, o.profile);
        double rps = batch / (c.ms.wall_ms * 1e-3);
        std::string graphics = "-", speedup = "-";
        if (o.graphics) {
          GraphicsRaster gp(dev, scene.mesh, w, h, batch, settings);
          Medians g = median_ms(o.repeats, [&] { gp.draw(items); });
          graphics = fmt::format("{:.0f}", batch / (g.wall_ms * 1e-3));
          speedup = fmt::format("{:.2f}x / {:.2f}x", g.wall_ms / c.ms.wall_ms, g.cpu_ms / c.ms.cpu_ms);
        }
        fmt::print("{:<14} {:>9} {:>5} {:>9.2f} {:>9.2f} {:>9.0f} {:>12} {:>16} {:>7.1f}% {:>9.0f}\n", scene.label,
                   fmt::format("{}x{}", w, h), batch, c.ms.wall_ms, c.ms.cpu_ms / batch, rps, graphics, speedup,
                   100 * c.coverage, c.first_ms);
      }
  if (o.backward) {
    // The gradient through the renderer against the antialiased forward alone, the same views.
    RenderSettings aa = settings;
    aa.antialias = true;
    fmt::print(
        "\nforward + backward (antialiased; the gradient of a loss on mask, rgb and depth with respect to the poses, "
        "and also to the vertex colours)\n");
    fmt::print("{:<14} {:>9} {:>5} {:>14} {:>14} {:>13} {:>10} {:>16} {:>9}\n", "mesh", "size", "batch", "forward ms",
               "fwd+bwd ms", "fwd+bwd r/s", "bwd/fwd", "+colours ms", "first ms");
    for (const Scene& scene : scenes)
      for (int size : o.sizes)
        for (int batch : o.batches) {
          int w = size, h = size == 112 ? 112 : 480;
          std::vector<RenderItem> items = views(scene.mesh, batch, size == 112, 7);
          Timing f = time_compute(dev, scene.mesh, items, w, h, aa, o.repeats, false);
          Timing b = time_compute(dev, scene.mesh, items, w, h, aa, o.repeats, o.profile, Gradient::Poses);
          Timing c = time_compute(dev, scene.mesh, items, w, h, aa, o.repeats, false, Gradient::PosesAndColours);
          fmt::print("{:<14} {:>9} {:>5} {:>14.2f} {:>14.2f} {:>13.0f} {:>9.2f}x {:>16.2f} {:>9.0f}\n", scene.label,
                     fmt::format("{}x{}", w, h), batch, f.ms.wall_ms, b.ms.wall_ms, batch / (b.ms.wall_ms * 1e-3),
                     b.ms.wall_ms / f.ms.wall_ms, c.ms.wall_ms, b.first_ms);
        }
  }
  fmt::print(
      "wall ms: median wall time of a replayed step (pose upload, submit, wait); cpu ms/r: median CPU time of\n"
      "all threads per render; renders/s = batch / wall time; graphics: Vulkan's graphics pipeline drawing the same\n"
      "views (colour, depth, xyz attachments copied to a buffer) on the same device; speed-up = its time / ours;\n"
      "first ms: the first run, which compiles the kernels the driver's cache does not hold.\n"
      "load average after: {}\n",
      load_average());
}

}  // namespace

void register_bench_render(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("render", "Renders/s of the compute renderer vs Vulkan's graphics pipeline");
  static Options options;
  cmd->add_option("--repeats", options.repeats, "Timed runs per case (after one warm-up); the median is shown")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("!--no-graphics", options.graphics, "Skip the graphics-pipeline comparison");
  cmd->add_flag("!--no-bop", options.bop, "Skip the BOP-sized mesh");
  cmd->add_option("--mesh", options.mesh, "Also time this mesh file");
  cmd->add_option("--sizes", options.sizes, "Output widths: 112 (112x112 crops) and/or 640 (640x480 frames)")
      ->delimiter(',')
      ->check(CLI::PositiveNumber);
  cmd->add_option("--batches", options.batches, "Batch sizes")->delimiter(',')->check(CLI::PositiveNumber);
  cmd->add_flag("--profile", options.profile, "Print the device time of each render pass (timestamps)");
  cmd->add_flag("--backward", options.backward,
                "Also time forward + backward (the gradient with respect to the poses, then also to the vertex "
                "colours) against the antialiased forward alone");
  cmd->callback([] { run_bench_render(options); });
}

}  // namespace vkp::cli
