// `vkpose bench rmtrack`: RMTrack's costs at batch 8 (paper-size model by default): the renderer alone, the network
// forward (evaluation graph), the whole training step (render + crop + forward + backward + Adam, one recorded
// step, host uploads included), each the median of replays after a warm-up; a profiled training step split by
// op kind; and tracking frames/s per refinement iteration (batch 1: upload, render, crop, network).
// The scene is synthetic: a 20,480-triangle bumpy sphere at random poses in front of a noise frame.
#include "models/rmtrack.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "layers/ops/crop_resize.h"
#include "models/rmtrack_geometry.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bench/support.h"
#include "trainers/cli/distributed_options.h"
#include "trainers/rmtrack/pipeline.h"

namespace vkp::cli {

namespace {

using bench::load_average;
using bench::median;
using bench::median_ms;

struct Options {
  int repeats = 5;
  int batch = 8;
  std::string model = "paper";
  int frame_width = 640, frame_height = 480;
  bool profile_table = false;
  bool torch = true;         // PyTorch's network step in the same run (scripts/bench_torch_vit.py --stem)
  std::string python;        // empty: VKPOSE_PYTHON, else /usr/bin/python3 if present, else python3
  std::string torch_script;  // empty: found by bench::find_script
};

// LINEMOD's intrinsics; the sphere (radius 50 mm) 0.5-0.9 m away, anywhere the crop stays mostly in the frame.
std::vector<RmtrackItem> make_items(int batch, const Options& o, std::shared_ptr<const std::vector<float>> frame,
                                    double diameter_m, Rng& rng) {
  Eigen::Matrix3d K;
  K << 572.4114, 0, 325.2611, 0, 573.57043, 242.04899, 0, 0, 1;
  K(0, 2) *= o.frame_width / 640.0;
  K(1, 2) *= o.frame_height / 480.0;
  std::vector<RmtrackItem> items(static_cast<size_t>(batch));
  for (RmtrackItem& it : items) {
    it.mesh = 0;
    it.K = K;
    it.diameter_m = diameter_m;
    it.frame = frame;
    rmtrack::Pose gt;
    gt.R = rmtrack::rotation_from_vector({rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)});
    gt.t_m = {rng.uniform(-0.1, 0.1), rng.uniform(-0.08, 0.08), rng.uniform(0.5, 0.9)};
    it.target = gt;
    it.source = rmtrack::perturb_pose(gt, {}, rng);
  }
  return items;
}

// The benchmarks' scene: a 20,480-triangle bumpy sphere in front of a noise frame, `o.batch` items at random poses.
struct BenchScene {
  MeshLibrary meshes;
  std::vector<RmtrackItem> items;
};

BenchScene make_scene(const Options& o) {
  BenchScene scene;
  scene.meshes.add(make_bumpy_sphere(5, 50.0, 0.1, 1));
  const double diameter_m = 2 * scene.meshes.mesh(0).bounding_radius() * 1e-3;
  Rng rng(3, "bench_rmtrack");
  auto frame = std::make_shared<std::vector<float>>(size_t(3 * o.frame_width * o.frame_height));
  for (float& v : *frame) v = float(rng.uniform());
  scene.items = make_items(o.batch, o, frame, diameter_m, rng);
  return scene;
}

struct Split {
  double render = 0, crop = 0, attention = 0, gemm = 0, conv = 0, optimizer = 0, other = 0;
  double total() const { return render + crop + attention + gemm + conv + optimizer + other; }
};

Split classify(const std::vector<OpTime>& times) {
  Split s;
  for (const OpTime& t : times) {
    const std::string& op = t.op;
    if (op.rfind("render", 0) == 0)
      s.render += t.total_ms;
    else if (op.rfind("crop_resize", 0) == 0)
      s.crop += t.total_ms;
    else if (op.rfind("scaled_dot_product_attention", 0) == 0)
      s.attention += t.total_ms;
    else if (op == "linear" || op == "matmul" || op.rfind("linear_", 0) == 0 || op.rfind("matmul_", 0) == 0)
      s.gemm += t.total_ms;
    else if (op.rfind("conv2d", 0) == 0)
      s.conv += t.total_ms;
    else if (op == "adam" || op.rfind("optim", 0) == 0)
      s.optimizer += t.total_ms;
    else
      s.other += t.total_ms;
  }
  return s;
}

// The renderer alone: B crops at the items' view-field windows, timed and printed.
void bench_render(const std::shared_ptr<Device>& dev, const MeshLibrary& meshes, const std::vector<RmtrackItem>& items,
                  const Options& o, int64_t S) {
  const int64_t B = o.batch;
  Graph g(dev);
  MeshTensors mt = meshes.to_graph(g);
  Tensor ids = g.input("ids", {B}, DType::I32), poses = g.input("poses", {B, 3, 4}), k = g.input("k", {B, 4}),
         crops = g.input("crops", {B, 4});
  Tensor rgb = render(mt, ids, poses, k, crops, int(S), int(S)).rgb;
  g.retain(rgb);
  CompiledStep step = g.compile();
  std::vector<float> pose_data, k_data, crop_data;
  for (const RmtrackItem& it : items) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) pose_data.push_back(float(it.source.R(r, c)));
      pose_data.push_back(float(it.source.t_m(r) * 1e3));
    }
    k_data.insert(k_data.end(), {float(it.K(0, 0)), float(it.K(1, 1)), float(it.K(0, 2)), float(it.K(1, 2))});
    auto w = rmtrack::view_field_crop(it.source.t_m, it.K, it.diameter_m, 1.4);
    crop_data.insert(crop_data.end(), {float(w.x0), float(w.y0), float(w.width), float(w.height)});
  }
  step.upload_int(ids, std::vector<int32_t>(size_t(B), 0));
  step.upload(poses, pose_data);
  step.upload(k, k_data);
  step.upload(crops, crop_data);
  const double render_ms = median_ms(o.repeats, [&] { step.run(); });
  fmt::print("render ({} crops of {}x{}):        {:9.2f} ms  ({} dispatches)\n", B, S, S, render_ms,
             step.stats().nodes);
}

// The network's forward pass (eval graph) on random inputs. Returns the median ms.
double bench_forward(const std::shared_ptr<Device>& dev, std::shared_ptr<ParameterStore> store,
                     const RmtrackConfig& model, const Options& o) {
  const int64_t B = o.batch, S = model.input_size;
  Graph g(dev, Graph::Mode::Capture, store);
  g.training = false;
  Rmtrack net(g, model);
  Tensor x = g.input("x", {B, 6, S, S});
  Tensor y = net(x);
  g.retain(y);
  CompiledStep step = g.compile();
  Rng data_rng(4, "bench_rmtrack.x");
  std::vector<float> xs(size_t(B * 6 * S * S));
  for (float& v : xs) v = float(data_rng.uniform());
  step.upload(x, xs);
  const double forward_ms = median_ms(o.repeats, [&] { step.run(); });
  fmt::print("network forward (eval graph):      {:9.1f} ms  ({} dispatches; first run {:.0f} ms)\n", forward_ms,
             step.stats().nodes, bench::first_run_ms());
  return forward_ms;
}

// The training step by device timestamps: its parts (render, crop, convolutions, attention, GEMM, Adam) and its
// largest ops, or every op with --profile.
void print_step_profile(const std::shared_ptr<Device>& dev, std::shared_ptr<ParameterStore> store,
                        const MeshLibrary& meshes, const RmtrackConfig& model, const RmtrackPipelineOptions& po,
                        const std::vector<RmtrackItem>& items, const Options& o) {
  std::vector<OpTime> times;
  {
    RmtrackPipelineOptions pp = po;
    pp.profile = true;
    RmtrackPipeline train(dev, store, meshes, model, pp);
    train.run(items);
    train.run(items);
    times = train.step().profile();
  }
  const Split parts = classify(times);
  const double total = parts.total();
  auto share = [&](double ms) { return total > 0 ? 100.0 * ms / total : 0.0; };
  fmt::print("training step by device timestamps: {:.1f} ms\n", total);
  for (auto [name, ms] : std::vector<std::pair<const char*, double>>{{"render", parts.render},
                                                                     {"crop_resize", parts.crop},
                                                                     {"stem convolutions", parts.conv},
                                                                     {"attention kernels", parts.attention},
                                                                     {"GEMM", parts.gemm},
                                                                     {"Adam", parts.optimizer},
                                                                     {"other", parts.other}})
    fmt::print("  {:<18} {:9.1f} ms  {:5.1f}%\n", name, ms, share(ms));
  if (o.profile_table) {
    fmt::print("{}", CompiledStep::format_profile(times));
  } else {
    fmt::print("largest ops (--profile for all):\n");
    std::vector<OpTime> top(times.begin(), times.begin() + std::min<size_t>(times.size(), 10));
    fmt::print("{}", CompiledStep::format_profile(top));
  }
}

// Tracking at batch 1: one refinement iteration (render + crop + network + pose update) per run, timed and
// printed.
void bench_tracking(const std::shared_ptr<Device>& dev, std::shared_ptr<ParameterStore> store,
                    const MeshLibrary& meshes, const RmtrackConfig& model, const RmtrackPipelineOptions& po,
                    const std::vector<RmtrackItem>& items, const Options& o) {
  RmtrackPipelineOptions to = po;
  to.batch = 1;
  to.training = false;
  RmtrackPipeline track(dev, store, meshes, model, to);
  std::vector<RmtrackItem> one = {items[0]};
  track.run(one);
  one[0].frame = nullptr;  // a frame is uploaded once; iterations re-render and re-run the network
  const double track_ms = median_ms(o.repeats, [&] {
    track.run(one);
    one[0].source = track.refined(one)[0];
  });
  fmt::print(
      "tracking, batch 1: {:.1f} ms per refinement iteration (render + crop + network + pose update) = "
      "{:.2f} frames/s at 1 iteration per frame\n",
      track_ms, 1000.0 / track_ms);
}

// The same network (stem, ViT, head), MSE and Adam in PyTorch on the CPU (no renderer or crop there), in the same
// run, next to vkpose's forward and training step.
void compare_with_torch(const Options& o, const RmtrackConfig& model, double forward_ms, double step_ms) {
  const std::string script = bench::find_script(o.torch_script, "bench_torch_vit.py");
  fmt::print("pytorch: {} ...\n", script);
  std::fflush(stdout);
  const nlohmann::json t = bench::run_json_command(fmt::format(
      "'{}' '{}' --stem {},{} --image {} --batch {} --depth {} --width {} --mlp {} --heads {} --repeats {} 2>&1",
      bench::find_python(o.python), script, model.stem_channels[0], model.stem_channels[1], model.input_size, o.batch,
      model.vit.depth, model.vit.width, model.vit.mlp_dim, model.vit.heads, o.repeats));
  if (t.contains("error")) {
    fmt::print("pytorch: not measured ({})\n", t["error"].get<std::string>());
  } else {
    const double torch_forward = t.value("forward_ms", 0.0), torch_step = t.value("step_ms", 0.0);
    fmt::print("pytorch {} ({} threads), network only:\n", t.value("torch", "?"), t.value("threads", 0));
    fmt::print("  forward       {:9.1f} ms   vkpose / pytorch = {:.2f}\n", torch_forward,
               torch_forward > 0 ? forward_ms / torch_forward : 0.0);
    fmt::print("  training step {:9.1f} ms   vkpose (with render + crop) / pytorch = {:.2f}\n", torch_step,
               torch_step > 0 ? step_ms / torch_step : 0.0);
  }
}

void run_bench_rmtrack(const Options& o) {
  if (o.repeats < 1 || o.batch < 1) fail("bench rmtrack: --repeats and --batch must be positive");
  const RmtrackConfig model = o.model == "paper" ? RmtrackConfig::paper() : RmtrackConfig::demo();
  std::shared_ptr<Device> dev = Device::open();
  fmt::print("device: {} (kernel profile {})\n", dev->profile().name, to_string(dev->profile().kernel_profile));
  fmt::print("model: {} ({}x{} crops, ViT depth {} width {} MLP {} heads {}), batch {}, frames {}x{}; {} repeats\n",
             o.model, model.input_size, model.input_size, model.vit.depth, model.vit.width, model.vit.mlp_dim,
             model.vit.heads, o.batch, o.frame_width, o.frame_height, o.repeats);
  fmt::print("load average at start: {:.2f}\n", load_average());

  const BenchScene scene = make_scene(o);
  const MeshLibrary& meshes = scene.meshes;
  const std::vector<RmtrackItem>& items = scene.items;
  const int64_t S = model.input_size;

  double step_ms = 0;
  bench_render(dev, meshes, items, o, S);
  auto store = std::make_shared<ParameterStore>(7);
  const double forward_ms = bench_forward(dev, store, model, o);
  RmtrackPipelineOptions po;
  po.batch = o.batch;
  po.frame_width = o.frame_width;
  po.frame_height = o.frame_height;
  po.training = true;
  po.optimizer.lr = 1e-4;
  float loss = 0;
  {
    RmtrackPipeline train(dev, store, meshes, model, po);
    step_ms = median_ms(o.repeats, [&] { loss = train.run(items); });
    fmt::print(
        "training step (render + crop + forward + backward + Adam): {:9.1f} ms  ({} dispatches, {} barriers; first "
        "run {:.0f} ms), loss {:.4f}\n",
        step_ms, train.step().stats().nodes, train.step().stats().barriers, bench::first_run_ms(), loss);
  }
  print_step_profile(dev, store, meshes, model, po, items, o);
  bench_tracking(dev, store, meshes, model, po, items, o);
  if (o.torch) compare_with_torch(o, model, forward_ms, step_ms);
  fmt::print("load average at end: {:.2f}\n", load_average());
}

// `vkpose bench ddp` (under mpirun): RMTrack's training step with the global batch split among the ranks, with the
// all-reduce overlapped with the backward pass and after it: the slowest rank's median step, samples/s, and how long
// the step waited on the all-reduce once its backward pass had ended.
void run_bench_ddp(const Options& o) {
  World& world = World::get();
  if (o.batch % world.size() != 0)
    fail("bench ddp: --batch {} (the global batch) does not divide among {} ranks", o.batch, world.size());
  const RmtrackConfig model = o.model == "paper" ? RmtrackConfig::paper() : RmtrackConfig::demo();
  std::shared_ptr<Device> dev = Device::open();
  const char* threads = std::getenv("LP_NUM_THREADS");
  fmt::print("device: {}; {} rank(s), LP_NUM_THREADS {}; load average {:.2f}\n", dev->profile().name, world.size(),
             threads ? threads : "unset", load_average());
  fmt::print("model: {} (ViT depth {} width {}), global batch {} = {} per rank, {} repeats\n", o.model,
             model.vit.depth, model.vit.width, o.batch, o.batch / world.size(), o.repeats);
  const BenchScene scene = make_scene(o);
  const MeshLibrary& meshes = scene.meshes;
  std::vector<RmtrackItem> mine;  // this rank's share of the global batch
  for (size_t b = size_t(world.rank()); b < scene.items.size(); b += size_t(world.size())) mine.push_back(scene.items[b]);
  RmtrackPipelineOptions po;
  po.batch = int(mine.size());
  po.frame_width = o.frame_width;
  po.frame_height = o.frame_height;
  po.training = true;
  po.optimizer.lr = 1e-4;
  for (bool overlap : {true, false}) {
    world.gradient_sync.overlap = overlap;
    auto store = std::make_shared<ParameterStore>(7);
    RmtrackPipeline train(dev, store, meshes, model, po);
    std::vector<double> exposed;
    const double step_ms = bench::slowest_rank(median_ms(o.repeats, [&] {
      train.run(mine);
      exposed.push_back(train.step().exposed_allreduce_ms());
    }));
    const double wait_ms = bench::slowest_rank(median(exposed));
    if (overlap)
      fmt::print("parameters: {:.2f} M ({:.1f} MiB of gradients)\n", double(store->total_floats()) / 1e6,
                 double(store->total_floats()) * 4.0 / (1 << 20));
    fmt::print(
        "{:<28} step {:8.1f} ms  {:7.2f} samples/s  waiting on the all-reduce {:6.1f} ms ({:4.1f}%)  {} command "
        "buffer(s), {} bucket(s); first run {:.0f} ms\n",
        overlap ? "all-reduce overlapped:" : "all-reduce after backward:", step_ms, 1000.0 * o.batch / step_ms,
        wait_ms, 100.0 * wait_ms / step_ms, train.step().stats().command_buffers,
        train.step().stats().gradient_buckets, bench::first_run_ms());
  }
}

}  // namespace

void register_bench_ddp(CLI::App& bench) {
  auto* cmd = bench.add_subcommand(
      "ddp", "RMTrack's data-parallel training step under mpirun: step time, samples/s, all-reduce wait");
  static Options options;
  options.model = "demo";
  cmd->add_option("--repeats", options.repeats, "Timed runs (after one warm-up); the median is shown")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--batch", options.batch, "Global batch size")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--model", options.model, "paper (112x112, 14 x 384) or demo (64x64, 2 x 128)")
      ->check(CLI::IsMember({"paper", "demo"}))
      ->capture_default_str();
  add_distributed_options(*cmd);
  cmd->callback([] { run_bench_ddp(options); });
}

void register_bench_rmtrack(CLI::App& bench) {
  auto* cmd = bench.add_subcommand("rmtrack", "RMTrack: render, network forward, full training step, tracking fps");
  static Options options;
  cmd->add_option("--repeats", options.repeats, "Timed runs (after one warm-up); the median is shown")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--batch", options.batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--model", options.model, "paper (112x112, 14 x 384) or demo (64x64, 2 x 128)")
      ->check(CLI::IsMember({"paper", "demo"}))
      ->capture_default_str();
  cmd->add_flag("--profile", options.profile_table, "Print every op of the profiled step");
  cmd->add_flag("!--no-torch", options.torch, "Skip the PyTorch comparison");
  cmd->add_option("--python", options.python, "Python with torch (default: VKPOSE_PYTHON or /usr/bin/python3)");
  cmd->add_option("--torch-script", options.torch_script, "The PyTorch side")
      ->default_str(bench::script_default("bench_torch_vit.py"));
  cmd->callback([] { run_bench_rmtrack(options); });
}

}  // namespace vkp::cli
