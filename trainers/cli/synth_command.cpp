// `vkpose synth objects|bop|sequence|events|landmarks --out DIR [--seed S]`: synthetic datasets in the real formats
// (data/synth.h), deterministic by seed, with progress on stdout.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>

#include "data/synth.h"
#include "data/synth_objects.h"
#include "label/synth_rgbd_sequence.h"
#include "render/renderer.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/option_checks.h"

namespace vkp::cli {

namespace {

struct SynthOptions {
  std::string out, device, size;
  uint64_t seed = 0;
  bool plain_objects = false;
};

void parse_size(const std::string& text, int& width, int& height) {
  if (text.empty()) return;
  if (std::sscanf(text.c_str(), "%dx%d", &width, &height) != 2 || width <= 0 || height <= 0)
    fail("--size '{}' is not WIDTHxHEIGHT", text);
  if (const std::string problem = render_size_problem(width, height); !problem.empty())
    fail("--size '{}': {}", text, problem);
}

synth::Progress print_progress() {
  return [](const std::string& line) {
    fmt::print("{}\n", line);
    std::fflush(stdout);
  };
}

// Runs `body` and reports where and how long.
template <typename Body>
void timed(const std::string& what, const std::string& out, Body body) {
  const auto start = std::chrono::steady_clock::now();
  body();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  fmt::print("synth {}: wrote {} in {:.1f} s\n", what, out, s);
}

CLI::App* add_common(CLI::App& synth, const char* name, const char* help, SynthOptions& o) {
  auto* cmd = synth.add_subcommand(name, help);
  cmd->add_option("--out", o.out, "Output directory")->required()->check(output_dir());
  cmd->add_option("--seed", o.seed, "Random seed (same seed, same files)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  return cmd;
}

void add_device(CLI::App* cmd, SynthOptions& o) {
  cmd->add_option("--device", o.device, "Device index or name substring");
}

void add_plain_objects(CLI::App* cmd, SynthOptions& o) {
  cmd->add_flag("--plain-objects", o.plain_objects, "The objects in plain colours, without the surface pattern");
}

// The common tail of a generator's callback: --size, --seed and progress into its config, then the timed run.
template <typename Config, typename Generate>
void run_generator(const std::string& what, const SynthOptions& o, Config& c, Generate generate) {
  parse_size(o.size, c.width, c.height);
  c.seed = o.seed;
  if constexpr (requires { c.surface_pattern; }) c.surface_pattern = !o.plain_objects;
  c.progress = print_progress();
  timed(what, o.out, [&] { generate(o.out, c, Device::open({.selector = o.device})); });
}

void register_synth_objects(CLI::App& synth) {
  static SynthOptions o;
  static std::vector<int> ids;
  auto* cmd =
      add_common(synth, "objects", "The procedural objects: models/obj_XXXXXX.ply (mm) and models/models_info.json", o);
  cmd->add_option("--objects", ids, "Object ids (default: all, 1..7)")->delimiter(',')->check(CLI::PositiveNumber);
  add_plain_objects(cmd, o);
  cmd->callback([] {
    timed("objects", o.out, [] {
      const std::vector<synth::SynthObject> objects = synth::make_objects(o.seed, !o.plain_objects, ids);
      synth::write_models(o.out, objects);
      for (const auto& ob : objects)
        fmt::print("obj {} {}: {} vertices, {} triangles, diameter {:.1f} mm{}\n", ob.obj_id, ob.name,
                   ob.mesh.vertex_count(), ob.mesh.triangle_count(), ob.info.diameter_m * 1e3,
                   ob.info.symmetric() ? ", symmetric" : "");
    });
  });
}

void register_synth_bop(CLI::App& synth) {
  static SynthOptions o;
  static synth::BopSynthConfig c;
  auto* cmd = add_common(synth, "bop",
                         "BOP scenes: random poses, backgrounds, lighting, occluding objects; rgb, depth, mask, "
                         "mask_visib and the scene JSON files per split",
                         o);
  add_device(cmd, o);
  add_plain_objects(cmd, o);
  cmd->add_option("--objects", c.obj_ids, "Object ids (default: all)")->delimiter(',')->check(CLI::PositiveNumber);
  cmd->add_option("--splits", c.splits, "Split directories")->delimiter(',')->capture_default_str();
  cmd->add_option("--scenes", c.scenes_per_split, "Scenes per split")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--images", c.images_per_scene, "Images per scene")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--objects-per-image", c.objects_per_image, "Annotated objects per image")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--instances-per-object", c.instances_per_object,
                  "Instances of each of those objects per image (BOP scenes with several of one object)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--occlusion", c.occlusion_probability, "Chance an object is put in front of an earlier one")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--depth-scale", c.depth_scale, "Depth PNG unit in mm")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--size", o.size, "Image size WIDTHxHEIGHT (default 640x480; LINEMOD's K is scaled)");
  cmd->add_option("--max-rotation-deg", c.max_rotation_deg,
                  "Object rotations: 180 uniform over SO(3), less: a random axis and an angle up to this")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 180.0));
  cmd->add_option("--z-min-mm", c.z_min_mm, "Nearest object depth (mm)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--z-max-mm", c.z_max_mm, "Farthest object depth (mm)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->callback([] {
    if (!(c.z_min_mm > 0 && c.z_max_mm >= c.z_min_mm))
      fail("synth bop: --z-min-mm {} and --z-max-mm {} must satisfy 0 < min <= max", c.z_min_mm, c.z_max_mm);
    run_generator("bop", o, c, synth::generate_bop);
  });
}

void register_synth_sequence(CLI::App& synth) {
  static SynthOptions o;
  static synth::SequenceSynthConfig c;
  auto* cmd =
      add_common(synth, "sequence", "BOP-layout tracking sequences: one object per scene on a smooth trajectory", o);
  add_device(cmd, o);
  cmd->add_option("--objects", c.obj_ids, "Object ids")
      ->delimiter(',')
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--scenes-per-object", c.scenes_per_object,
                  "Scenes per object (object k: scenes k n .. k n + n - 1), each with its own trajectory, background "
                  "and lighting")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--frames", c.frames, "Frames per scene")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--fps", c.fps, "Frame rate of the trajectory")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--split", c.split, "Split directory")->capture_default_str();
  cmd->add_option("--size", o.size, "Image size WIDTHxHEIGHT (default 640x480)");
  add_plain_objects(cmd, o);
  cmd->callback([] { run_generator("sequence", o, c, synth::generate_sequence); });
}

void register_synth_rgbd_sequence(CLI::App& synth) {
  static SynthOptions o;
  static label::RgbdSequenceConfig c;
  auto* cmd = add_common(synth, "rgbd-sequence",
                         "RGB-D sequence for `vkpose label`: objects on an ArUco-marked table along a hand-held-like "
                         "camera path with depth noise; BOP layout with the full scene_gt.json and the first frame "
                         "alone in scene_gt_0.json",
                         o);
  add_device(cmd, o);
  cmd->add_option("--objects", c.obj_ids, "Object ids on the table (at most 5)")
      ->delimiter(',')
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--frames", c.frames, "Frames")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--fps", c.fps, "Frame rate of the camera path")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--arc-deg", c.arc_deg, "The camera swings this far around the table and back")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 180.0));
  cmd->add_option("--depth-noise-mm", c.depth_noise_mm_at_1m, "Depth noise sigma at 1 m (grows with depth^2)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--split", c.split, "Split directory")->capture_default_str();
  cmd->add_option("--size", o.size, "Image size WIDTHxHEIGHT (default 640x480; LINEMOD's K is scaled)");
  cmd->callback([] { run_generator("rgbd-sequence", o, c, label::generate_rgbd_sequence); });
}

void register_synth_events(CLI::App& synth) {
  static SynthOptions o;
  static synth::EventsSynthConfig c;
  static bool no_objects = false;
  auto* cmd = add_common(synth, "events",
                         "Event Camera Dataset sequence (ESIM): events.txt, groundtruth.txt, images.txt + images/, "
                         "imu.txt, calib.txt",
                         o);
  add_device(cmd, o);
  cmd->add_option("--duration", c.duration_s, "Length (s)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--rate", c.render_rate_hz, "Internal render rate (Hz)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--contrast", c.sim.contrast_pos, "Contrast threshold C (log intensity), both polarities")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--contrast-sigma", c.sim.contrast_sigma, "Standard deviation of C per pixel")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--noise-rate", c.sim.noise_rate_hz, "Noise events per pixel and second")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--no-objects", no_objects, "The textured poster alone (no objects in front)");
  cmd->add_option("--size", o.size, "Sensor size WIDTHxHEIGHT (default 240x180, DAVIS240C)");
  cmd->callback([] {
    int w = c.width, h = c.height;
    parse_size(o.size, c.width, c.height);
    c.fx *= double(c.width) / w, c.fy *= double(c.height) / h;
    c.cx = (c.width - 1) / 2.0, c.cy = (c.height - 1) / 2.0;
    c.sim.contrast_neg = c.sim.contrast_pos;
    c.objects = !no_objects;
    c.seed = o.seed;
    c.progress = print_progress();
    timed("events", o.out, [] { synth::generate_events(o.out, c, Device::open({.selector = o.device})); });
  });
}

void register_synth_landmarks(CLI::App& synth) {
  static SynthOptions o;
  static synth::LandmarksSynthConfig c;
  auto* cmd = add_common(synth, "landmarks",
                         "Cambridge Landmarks scene: dataset_train.txt, dataset_test.txt and seqN/ images", o);
  add_device(cmd, o);
  cmd->add_option("--frames", c.frames_per_sequence, "Frames per sequence")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--train-sequences", c.train_sequences, "Sequences in dataset_train.txt")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--test-sequences", c.test_sequences, "Sequences in dataset_test.txt")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--buildings", c.buildings, "Buildings around the square")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--size", o.size, "Image size WIDTHxHEIGHT (default 455x256)");
  cmd->callback([] { run_generator("landmarks", o, c, synth::generate_landmarks); });
}

}  // namespace

void register_synth(CLI::App& app) {
  auto* synth = app.add_subcommand(
      "synth", "Generate synthetic datasets (BOP, RGB-D labeling sequences, Event Camera Dataset, Cambridge)");
  synth->require_subcommand(1);
  register_synth_objects(*synth);
  register_synth_bop(*synth);
  register_synth_sequence(*synth);
  register_synth_rgbd_sequence(*synth);
  register_synth_events(*synth);
  register_synth_landmarks(*synth);
}

}  // namespace vkp::cli
