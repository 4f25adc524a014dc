#include "trainers/rmtrack/train.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <charconv>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "render/image_io.h"
#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/gradient_sync.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "trainers/io/checkpoint.h"
#include "trainers/rmtrack/data.h"
#include "trainers/rmtrack/pipeline.h"

namespace vkp {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

// The item of sample `s` refined from `source`; with `symmetric_target`, towards the symmetric equivalent of `target`
// closest to the source (RmtrackTrainConfig::symmetric_target).
RmtrackItem make_item(RmtrackDataset& data, const RmtrackSample& s, const rmtrack::Pose& source,
                      const rmtrack::Pose& target, bool symmetric_target) {
  const RmtrackObject& obj = data.object(s.obj_id);
  RmtrackItem it;
  it.mesh = obj.mesh;
  it.source = source;
  it.K = s.K;
  it.diameter_m = obj.diameter_m;
  it.frame = data.frame(s.rgb_path);
  it.target = symmetric_target ? rmtrack::closest_symmetric_pose(target, source, obj.symmetries) : target;
  return it;
}

// Uniform over SO(3): a unit quaternion from four normal deviates.
Eigen::Matrix3d uniform_rotation(Rng& rng) {
  Eigen::Quaterniond q;
  do q = Eigen::Quaterniond(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  while (q.squaredNorm() < 1e-12);
  return q.normalized().toRotationMatrix();
}

// The sample's object at a random rotation (its translation kept, so it stays where objects of the dataset are),
// perturbed as usual, its frame made in the step (RmtrackTrainConfig::synthetic_fraction).
RmtrackItem make_synthetic_item(RmtrackDataset& data, const RmtrackSample& s, const RmtrackTrainConfig& c, Rng& rng) {
  rmtrack::Pose target = s.gt;
  target.R = uniform_rotation(rng);
  RmtrackItem it = make_item(data, s, rmtrack::perturb_pose(target, c.perturbation, rng), target, c.symmetric_target);
  const rmtrack::ViewFieldWindow w = rmtrack::view_field_crop(it.source.t_m, it.K, it.diameter_m, c.crop_scale);
  RmtrackSyntheticFrame f;
  const double width = std::min(w.width, double(data.width())), height = std::min(w.height, double(data.height()));
  f.background_window = {rng.uniform(0, double(data.width()) - width), rng.uniform(0, double(data.height()) - height),
                         width, height};
  const double gain = rng.uniform(0.7, 1.3);
  for (double& l : f.light) l = gain * rng.uniform(0.88, 1.12);
  it.synthetic = f;
  return it;
}

// Each item's frame crop and rendering side by side, as the network's input tensors hold them.
void dump_inputs(RmtrackPipeline& pipeline, const std::string& dir) {
  const int S = int(pipeline.model_config().input_size), B = pipeline.options().batch;
  const std::vector<float> crops = pipeline.step().read(pipeline.frame_crop());
  const std::vector<float> renders = pipeline.step().read(pipeline.rendered());
  std::filesystem::create_directories(dir);
  const size_t plane = size_t(S) * size_t(S);
  for (int b = 0; b < B; ++b) {
    std::vector<float> pair(3 * plane * 2);
    for (size_t c = 0; c < 3; ++c)
      for (size_t y = 0; y < size_t(S); ++y)
        for (size_t x = 0; x < size_t(S); ++x) {
          const size_t src = (size_t(b) * 3 + c) * plane + y * size_t(S) + x;
          pair[c * plane * 2 + y * size_t(2 * S) + x] = crops[src];
          pair[c * plane * 2 + y * size_t(2 * S) + size_t(S) + x] = renders[src];
        }
    write_png((std::filesystem::path(dir) / fmt::format("input_{:03d}.png", b)).string(),
              planar_to_rgb8(pair, 2 * S, S));
  }
}

// One step's frame crops, renderings and labels appended to `out` (RmtrackTrainConfig::export_samples).
void export_step(RmtrackPipeline& pipeline, const std::vector<RmtrackItem>& items, std::ofstream& out,
                 const std::string& path) {
  auto put = [&](const std::vector<float>& v) {
    out.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(float)));
  };
  put(pipeline.step().read(pipeline.frame_crop()));
  put(pipeline.step().read(pipeline.rendered()));
  std::vector<float> labels;
  for (const RmtrackItem& it : items)
    for (double v : rmtrack::relative_pose_label(it.source, *it.target)) labels.push_back(float(v));
  put(labels);
  out.flush();
  if (!out) fail("rmtrack: writing the exported samples '{}' failed (disk full?)", path);
}

uint64_t parse_u64(const std::map<std::string, std::string>& extra, const std::string& key, const std::string& path) {
  auto it = extra.find(key);
  if (it == extra.end()) fail("rmtrack: checkpoint '{}' has no '{}' (the sampling RNG state)", path, key);
  uint64_t value = 0;
  auto [end, ec] = std::from_chars(it->second.data(), it->second.data() + it->second.size(), value);
  if (ec != std::errc() || end != it->second.data() + it->second.size())
    fail("rmtrack: checkpoint '{}': '{}' is '{}', not a non-negative integer", path, key, it->second);
  return value;
}

// One refinement iteration from perturbed ground truth over the validation samples (the same perturbations at
// every validation: their RNG restarts from the seed). Data-parallel, each rank scores every ranks-th batch and the
// sums are added up across the ranks, so every rank returns the figures of the whole validation set.
RmtrackValidation validate(RmtrackPipeline& pipeline, RmtrackDataset& data, const std::vector<size_t>& samples,
                           const RmtrackTrainConfig& c, int step) {
  RmtrackValidation v;
  v.step = step;
  World& world = World::get();
  Rng rng(c.seed, "rmtrack.validation");
  const size_t B = size_t(pipeline.options().batch);
  double add_initial = 0, add_refined = 0, correct_initial = 0, correct_refined = 0;
  const bool flow = pipeline.model_config().flow_head;
  if (flow)
    for (rmtrack::PoseSolver solver : {rmtrack::PoseSolver::Flow, rmtrack::PoseSolver::FlowPnp})
      v.flow_solvers.push_back({.solver = solver});
  std::vector<double> unsolved(v.flow_solvers.size(), 0.0);
  for (size_t first = 0, batch = 0; first < samples.size(); first += B, ++batch) {
    std::vector<rmtrack::Pose> starts;  // drawn on every rank, so each batch's perturbations are the same
    for (size_t b = 0; b < B; ++b)
      starts.push_back(
          rmtrack::perturb_pose(data.samples()[samples[std::min(first + b, samples.size() - 1)]].gt, c.perturbation,
                                rng));
    if (batch % size_t(world.size()) != size_t(world.rank())) continue;
    std::vector<RmtrackItem> items;
    for (size_t b = 0; b < B; ++b) {
      const RmtrackSample& s = data.samples()[samples[std::min(first + b, samples.size() - 1)]];
      items.push_back(make_item(data, s, starts[b], s.gt, false));
    }
    pipeline.run(items);
    const std::vector<rmtrack::Pose> refined = pipeline.refined(items);
    std::vector<rmtrack::FlowPoseResult> fits;
    if (flow) fits = pipeline.flow_fits(items);
    for (size_t b = 0; b < B && first + b < samples.size(); ++b) {
      const RmtrackSample& s = data.samples()[samples[first + b]];
      const RmtrackObject& obj = data.object(s.obj_id);
      auto error = [&](const rmtrack::Pose& est) {
        return obj.symmetric ? obj.points->adds_m(s.gt, est) : metrics::add_m(obj.points->points(), s.gt, est);
      };
      for (size_t k = 0; k < v.flow_solvers.size(); ++k) {
        RmtrackValidation::SolverScore& f = v.flow_solvers[k];
        const rmtrack::Pose est = rmtrack::solved_pose(f.solver, refined[b], fits[b]);
        const double e = error(est);
        f.accuracy += e < 0.1 * obj.diameter_m;
        f.mean_add_m += e;
        f.mean_rotation_deg += metrics::rotation_error_deg(est.R, s.gt.R);
        f.mean_translation_m += (est.t_m - s.gt.t_m).norm();
        unsolved[k] += !fits[b].solved;
      }
      const double e0 = error(items[b].source), e1 = error(refined[b]);
      v.mean_rotation_initial_deg += metrics::rotation_error_deg(items[b].source.R, s.gt.R);
      v.mean_rotation_refined_deg += metrics::rotation_error_deg(refined[b].R, s.gt.R);
      v.mean_translation_initial_m += (items[b].source.t_m - s.gt.t_m).norm();
      v.mean_translation_refined_m += (refined[b].t_m - s.gt.t_m).norm();
      add_initial += e0;
      add_refined += e1;
      correct_initial += e0 < 0.1 * obj.diameter_m;
      correct_refined += e1 < 0.1 * obj.diameter_m;
    }
  }
  std::vector<double*> sums = {&add_initial,
                               &add_refined,
                               &correct_initial,
                               &correct_refined,
                               &v.mean_rotation_initial_deg,
                               &v.mean_rotation_refined_deg,
                               &v.mean_translation_initial_m,
                               &v.mean_translation_refined_m};
  for (size_t k = 0; k < v.flow_solvers.size(); ++k) {
    RmtrackValidation::SolverScore& f = v.flow_solvers[k];
    sums.insert(sums.end(), {&f.accuracy, &f.mean_add_m, &f.mean_rotation_deg, &f.mean_translation_m, &unsolved[k]});
  }
  if (world.distributed()) {
    std::vector<double> packed;
    for (double* p : sums) packed.push_back(*p);
    world.sum(packed.data(), packed.size(), fmt::format("the validation sums at step {}", step));
    for (size_t i = 0; i < sums.size(); ++i) *sums[i] = packed[i];
  }
  for (size_t k = 0; k < v.flow_solvers.size(); ++k) v.flow_solvers[k].unsolved = size_t(unsolved[k]);
  v.frames = samples.size();
  if (v.frames) {
    v.accuracy_initial = correct_initial / double(v.frames);
    v.accuracy_refined = correct_refined / double(v.frames);
    v.mean_add_initial_m = add_initial / double(v.frames);
    v.mean_add_refined_m = add_refined / double(v.frames);
    for (double* m : {&v.mean_rotation_initial_deg, &v.mean_rotation_refined_deg, &v.mean_translation_initial_m,
                      &v.mean_translation_refined_m})
      *m /= double(v.frames);
    for (RmtrackValidation::SolverScore& f : v.flow_solvers)
      for (double* m : {&f.accuracy, &f.mean_add_m, &f.mean_rotation_deg, &f.mean_translation_m})
        *m /= double(v.frames);
  }
  return v;
}

}  // namespace

std::string rmtrack_train_config_json(const RmtrackTrainConfig& c) {
  const rmtrack::Perturbation& p = c.perturbation;
  return nlohmann::json{
      {"model", nlohmann::json::parse(rmtrack_config_json(c.model))},
      {"split", c.split},
      {"scenes", c.scenes},
      {"val_split", c.val_split},
      {"val_scenes", c.val_scenes},
      {"val_fraction", c.val_carve.fraction},
      {"val_chunk", c.val_carve.chunk},
      {"min_visib_fract", c.min_visib_fract},
      {"batch", c.batch},
      {"lr", c.lr},
      {"lr_schedule", c.lr_schedule == RmtrackTrainConfig::LrSchedule::Cosine ? "cosine" : "constant"},
      {"warmup_steps", c.warmup_steps},
      {"optimizer", "adam"},
      {"perturbation",
       {{"rotation_deg", p.rotation_deg}, {"xy_m", p.xy_m}, {"z_m", p.z_m}, {"min_z_fraction", p.min_z_fraction}}},
      {"crop_scale", c.crop_scale},
      {"symmetric_target", c.symmetric_target},
      {"loss", rmtrack_loss_name(c.loss)},
      {"loss_points", c.loss_points},
      {"synthetic_fraction", c.synthetic_fraction},
      {"flow_loss_weight", c.flow_loss_weight},
      {"render_loss_weight", c.render_loss_weight},
      {"seed", c.seed}}
      .dump();
}

double rmtrack_learning_rate(const RmtrackTrainConfig& c, int step) {
  const double warm = c.warmup_steps > 0 ? std::min(1.0, double(step + 1) / double(c.warmup_steps)) : 1.0;
  if (c.lr_schedule == RmtrackTrainConfig::LrSchedule::Constant) return c.lr * warm;
  const double progress = c.steps > 1 ? double(step) / double(c.steps - 1) : 0.0;
  constexpr double kFinal = 0.01, kPi = 3.14159265358979323846;
  return c.lr * warm * (kFinal + (1.0 - kFinal) * 0.5 * (1.0 + std::cos(kPi * progress)));
}

namespace {

// Refuses a config that cannot train; a flow loss turns the model's flow head on.
void check_train_config(RmtrackTrainConfig& c) {
  if (c.flow_loss_weight < 0) fail("rmtrack: flow loss weight {} must not be negative", c.flow_loss_weight);
  if (c.render_loss_weight < 0) fail("rmtrack: render loss weight {} must not be negative", c.render_loss_weight);
  if (c.flow_loss_weight > 0) c.model.flow_head = true;  // saved with the model config, so the tracker loads it
  if (c.batch < 1) fail("rmtrack: batch {} must be positive", c.batch);
  if (c.steps < 1) fail("rmtrack: steps {} must be positive", c.steps);
  if (c.warmup_steps < 0) fail("rmtrack: warmup steps {} must not be negative", c.warmup_steps);
  if (c.checkpoint_every < 0 || c.val_every < 0 || c.val_frames < 0)
    fail("rmtrack: checkpoint_every, val_every and val_frames must not be negative");
}

// The training samples and the validation samples: the validation scenes' (of `val_split`, leaving the training
// scenes when that is the training split), or chunks of the training scenes; at most val_frames of them, evenly
// spread.
struct RmtrackSamples {
  std::unique_ptr<RmtrackDataset> data, val_data;  // val_data: only with validation scenes
  std::vector<size_t> train, val;                  // indices into data's samples, and into the validation data's
  RmtrackDataset& validation_data() { return val_data ? *val_data : *data; }
};
RmtrackSamples split_samples(const RmtrackTrainConfig& c) {
  RmtrackSamples out;
  const bool separate_val = !c.val_scenes.empty();
  const std::string val_split = c.val_split.empty() ? c.split : c.val_split;
  RmtrackDatasetOptions train_options{
      .root = c.dataset, .split = c.split, .scenes = c.scenes, .min_visib_fract = c.min_visib_fract};
  if (separate_val && val_split == c.split) {  // the validation scenes leave the training scenes
    const std::set<int> held(c.val_scenes.begin(), c.val_scenes.end());
    for (int scene : c.scenes)
      if (held.count(scene)) fail("rmtrack: scene {} is both a training and a validation scene", scene);
    if (train_options.scenes.empty()) train_options.scenes = list_scenes(c.dataset, c.split);
    std::erase_if(train_options.scenes, [&](int scene) { return held.count(scene) > 0; });
    if (train_options.scenes.empty()) fail("rmtrack: the validation scenes take every scene of split '{}'", c.split);
  }
  out.data = std::make_unique<RmtrackDataset>(train_options);
  RmtrackDataset& data = *out.data;

  // Training and held-out samples: the validation scenes' (another dataset), or chunks of the training scenes.
  std::vector<size_t>& train = out.train;
  std::vector<size_t> held_out;
  std::vector<bool> held(data.samples().size(), false);
  if (!separate_val) {
    std::vector<SequenceFrame> frames;
    for (const RmtrackSample& s : data.samples()) frames.push_back({s.scene_id, s.im_id});
    held = carve_validation_chunks(frames, c.val_carve);
  }
  for (size_t i = 0; i < data.samples().size(); ++i) (held[i] ? held_out : train).push_back(i);
  if (train.empty()) fail("rmtrack: every sample of '{}' is held out for validation", c.dataset);
  if (separate_val) {
    out.val_data = std::make_unique<RmtrackDataset>(RmtrackDatasetOptions{
        .root = c.dataset, .split = val_split, .scenes = c.val_scenes, .min_visib_fract = c.min_visib_fract});
    for (size_t i = 0; i < out.val_data->samples().size(); ++i) held_out.push_back(i);
  }
  // At most val_frames of them, evenly spread.
  std::vector<size_t>& val = out.val;
  if (c.val_frames > 0 && !held_out.empty()) {
    const size_t count = std::min(held_out.size(), size_t(c.val_frames));
    for (size_t k = 0; k < count; ++k) val.push_back(held_out[k * held_out.size() / count]);
  }
  return out;
}

// The training step's options for frames of `data`.
// Data-parallel (under mpirun): each rank's step takes its share of the global batch, c.batch / ranks items.
RmtrackPipelineOptions training_pipeline_options(const RmtrackTrainConfig& c, const RmtrackDataset& data) {
  RmtrackPipelineOptions po;
  po.batch = c.batch / World::get().size();
  po.frame_width = data.width();
  po.frame_height = data.height();
  po.training = true;
  po.optimizer.kind = OptimizerKind::Adam;
  po.optimizer.lr = c.lr;
  po.crop_scale = c.crop_scale;
  po.profile = c.profile;
  po.loss = c.loss;
  po.loss_points = c.loss_points;
  po.synthetic_frames = c.synthetic_fraction > 0;
  po.flow_loss_weight = c.flow_loss_weight;
  po.render_loss_weight = c.render_loss_weight;
  return po;
}

// A training batch: each item a random training sample at a fresh perturbation of its pose, or a synthetic frame.
void draw_items(RmtrackDataset& data, const std::vector<size_t>& train, const RmtrackTrainConfig& c, Rng& rng,
                std::vector<RmtrackItem>& items) {
  for (RmtrackItem& it : items) {
    const RmtrackSample& sample = data.samples()[train[rng.below(train.size())]];
    if (c.synthetic_fraction > 0 && rng.uniform() < c.synthetic_fraction) {
      it = make_synthetic_item(data, sample, c, rng);
      continue;
    }
    it = make_item(data, sample, rmtrack::perturb_pose(sample.gt, c.perturbation, rng), sample.gt, c.symmetric_target);
  }
}

}  // namespace

RmtrackTrainResult train_rmtrack(std::shared_ptr<Device> device, const RmtrackTrainConfig& config,
                                 const RmtrackTrainCallbacks& callbacks) {
  RmtrackTrainConfig c = config;
  check_train_config(c);
  // Data-parallel: every rank draws the same global batch (the same RNG) and trains on the items at its positions
  // (rank, rank + ranks, ...); the step averages the gradients, the losses printed are the ranks' mean.
  World& world = World::get();
  const int ranks = world.size();
  if (c.batch % ranks != 0) fail("rmtrack: batch {} (the global batch) does not divide among {} ranks", c.batch, ranks);
  RmtrackSamples samples = split_samples(c);
  RmtrackDataset& data = *samples.data;
  RmtrackDataset& vdata = samples.validation_data();
  const std::vector<size_t>& train = samples.train;
  const std::vector<size_t>& val = samples.val;

  auto store = std::make_shared<ParameterStore>(c.seed);
  const RmtrackPipelineOptions po = training_pipeline_options(c, data);
  RmtrackPipeline pipeline(device, store, data.meshes(), c.model, po);
  std::unique_ptr<RmtrackPipeline> val_pipeline;
  if (!val.empty()) {
    RmtrackPipelineOptions vo = po;
    vo.training = false;
    vo.synthetic_frames = false;
    vo.flow_loss_weight = 0;
    vo.render_loss_weight = 0;
    vo.profile = false;
    vo.frame_width = vdata.width();
    vo.frame_height = vdata.height();
    val_pipeline = std::make_unique<RmtrackPipeline>(device, store, vdata.meshes(), c.model, vo);
  }

  RmtrackTrainResult result;
  result.train_samples = train.size();
  result.val_samples = val.size();
  result.nodes = pipeline.step().stats().nodes;
  result.barriers = pipeline.step().stats().barriers;

  Rng rng(c.seed, "rmtrack.samples");  // sample choice and perturbation, in that order per item
  const std::string config_json = rmtrack_train_config_json(c);
  if (!c.resume.empty()) {
    CheckpointInfo info = load_checkpoint(c.resume, *store, pipeline.optimizer(), config_json);
    if (info.step >= uint64_t(c.steps))
      fail("rmtrack: checkpoint '{}' is at step {}; --steps {} (the total) leaves nothing to train", c.resume,
           info.step, c.steps);
    rng.set_state(parse_u64(info.extra, "rmtrack.rng", c.resume));
    result.first_step = int(info.step);
    pipeline.step().set_runs(info.step);
  }
  double excluded_ms = 0;  // checkpoints and validation, kept out of the per-step time
  auto save = [&](int steps_done) {
    if (!world.root()) return;  // every rank holds the same parameters
    auto begin = Clock::now();
    save_checkpoint(c.checkpoint, *store, pipeline.optimizer(),
                    {.step = uint64_t(steps_done),
                     .epoch = 0,
                     .config_json = config_json,
                     .extra = {{"rmtrack.rng", std::to_string(rng.state())}}});
    excluded_ms += ms_since(begin);
  };
  auto run_validation = [&](int steps_done) {
    if (!val_pipeline) return;
    auto begin = Clock::now();
    result.validations.push_back(validate(*val_pipeline, vdata, val, c, steps_done));
    if (callbacks.validation) callbacks.validation(result.validations.back());
    excluded_ms += ms_since(begin);
  };

  std::ofstream exported;
  if (!c.export_samples.empty() && ranks > 1) fail("rmtrack: --export-samples runs on one rank only");
  if (!c.export_samples.empty()) {
    exported.open(c.export_samples, std::ios::binary | (result.first_step > 0 ? std::ios::app : std::ios::trunc));
    if (!exported) fail("rmtrack: cannot write the exported samples '{}'", c.export_samples);
  }
  double device_ms = 0;
  const auto start = Clock::now();
  auto last_report = start;
  std::vector<RmtrackItem> global_items(size_t(c.batch)), items;
  auto mean_over_ranks = [&](double value, const char* what, int step) {
    return ranks > 1 ? world.average(value, fmt::format("the mean {} of step {}", what, step + 1)) : value;
  };
  for (int s = result.first_step; s < c.steps; ++s) {
    draw_items(data, train, c, rng, global_items);
    items.clear();
    for (size_t b = size_t(world.rank()); b < global_items.size(); b += size_t(ranks)) items.push_back(global_items[b]);
    const double zero_loss = mean_over_ranks(pipeline.zero_prediction_loss(items), "zero-prediction loss", s);
    result.zero_prediction_losses.push_back(float(zero_loss));
    result.zero_prediction_loss += zero_loss / double(c.steps - result.first_step);
    pipeline.optimizer()->set_lr(rmtrack_learning_rate(c, s));
    const float rank_loss = pipeline.run(items);
    if (!std::isfinite(rank_loss)) fail("rmtrack: loss became {} at step {}", rank_loss, s);
    const float loss = float(mean_over_ranks(rank_loss, "loss", s));
    result.losses.push_back(loss);
    if (c.flow_loss_weight > 0) {
      result.flow_losses.push_back(float(mean_over_ranks(pipeline.flow_loss(), "flow loss", s)));
      result.zero_flow_loss += mean_over_ranks(pipeline.zero_flow_loss(), "zero-flow loss", s) /
                               double(c.steps - result.first_step);
    }
    if (s == result.first_step && !c.dump_inputs_dir.empty() && world.root()) dump_inputs(pipeline, c.dump_inputs_dir);
    if (exported.is_open()) export_step(pipeline, items, exported, c.export_samples);
    if (c.profile) device_ms += pipeline.step().device_ms();
    if (const int every = World::get().gradient_sync.check_sync_every; every > 0 && (s + 1) % every == 0)
      check_parameters_in_sync(*store, fmt::format("after step {}", s + 1));
    const auto now = Clock::now();
    if (callbacks.progress && (s + 1 == c.steps || std::chrono::duration<double>(now - last_report).count() > 1.0)) {
      const double elapsed_s = (ms_since(start) - excluded_ms) / 1e3;
      callbacks.progress(s + 1, loss, (s + 1 - result.first_step) / elapsed_s);
      last_report = now;
    }
    if (c.val_every > 0 && (s + 1) % c.val_every == 0 && s + 1 != c.steps) run_validation(s + 1);
    if (!c.checkpoint.empty() && (s + 1 == c.steps || (c.checkpoint_every > 0 && (s + 1) % c.checkpoint_every == 0)))
      save(s + 1);
  }
  const int trained = c.steps - result.first_step;
  result.wall_ms_per_step = (ms_since(start) - excluded_ms) / trained;
  run_validation(c.steps);
  if (c.profile) {
    result.device_ms_per_step = device_ms / trained;
    result.profile_table = CompiledStep::format_profile(pipeline.step().profile());
  }
  return result;
}

}  // namespace vkp
