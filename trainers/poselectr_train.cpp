#include "trainers/poselectr_train.h"

#include <fmt/ranges.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <numeric>
#include <set>

#include "data/bop.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/loss.h"
#include "layers/optimizers.h"
#include "runtime/clock.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bop_pose_common.h"
#include "trainers/checkpoint.h"
#include "trainers/rmtrack_data.h"
#include "trainers/schedules.h"

namespace vkp {

// ---------------------------------------------------------------------------------------------------------------
// The compiled step.

PoseLecTrPipeline::PoseLecTrPipeline(std::shared_ptr<Device> device, std::shared_ptr<ParameterStore> store,
                                     const PoseLecTrConfig& config, bool training)
    : config_(config), training_(training) {
  graph_ = std::make_unique<Graph>(std::move(device), Graph::Mode::Capture, std::move(store));
  Graph& g = *graph_;
  g.training = training;
  const int64_t b = config.batch;
  frames_ = g.input("frames", {b * config.frames, 3, config.image_height, config.image_width});
  PoseLecTrOutputs out = build_poselectr(g, frames_, config);
  rotation_ = out.rotation6d;
  translation_ = out.translation;
  g.retain(rotation_);
  g.retain(translation_);
  if (training) {
    target_rotation_ = g.input("target_rotation6d", {b, 6});
    target_translation_ = g.input("target_translation", {b, 3});
    loss_ = add(mse_loss(rotation_, target_rotation_), mse_loss(translation_, target_translation_));
    g.backward(loss_);
    optimizer_ = std::make_unique<Optimizer>(g, OptimizerConfig{.kind = OptimizerKind::Adam, .lr = config.lr});
  }
  step_ = std::make_unique<CompiledStep>(g.compile(false));
}

PoseLecTrPipeline::~PoseLecTrPipeline() = default;

float PoseLecTrPipeline::run(const std::vector<const PoseLecTrExample*>& batch) {
  const size_t b = size_t(config_.batch), image_floats = size_t(3 * config_.image_height * config_.image_width);
  if (batch.size() != b) fail("poselectr: a step takes {} examples, got {}", b, batch.size());
  std::vector<float> frames(b * size_t(config_.frames) * image_floats), rot(b * 6), trans(b * 3);
  for (size_t i = 0; i < b; ++i) {
    const PoseLecTrExample& e = *batch[i];
    if (e.image.size() != image_floats * size_t(config_.frames))
      fail("poselectr: example {} has {} floats, the model takes T = {} frames of 3 x {} x {}", i, e.image.size(),
           config_.frames, config_.image_height, config_.image_width);
    std::copy(e.image.begin(), e.image.end(), frames.begin() + ptrdiff_t(i * e.image.size()));
    std::copy_n(e.target.begin(), 6, rot.begin() + ptrdiff_t(6 * i));
    std::copy_n(e.target.begin() + 6, 3, trans.begin() + ptrdiff_t(3 * i));
  }
  step_->upload(frames_, frames);
  if (training_) {
    step_->upload(target_rotation_, rot);
    step_->upload(target_translation_, trans);
  }
  step_->run();
  return training_ ? step_->read_scalar(loss_) : 0.0f;
}

std::vector<float> PoseLecTrPipeline::predictions() const {
  std::vector<float> rot = step_->read(rotation_), trans = step_->read(translation_);
  std::vector<float> out(size_t(config_.batch) * 9);
  for (size_t i = 0; i < size_t(config_.batch); ++i) {
    std::copy_n(rot.begin() + ptrdiff_t(6 * i), 6, out.begin() + ptrdiff_t(9 * i));
    std::copy_n(trans.begin() + ptrdiff_t(3 * i), 3, out.begin() + ptrdiff_t(9 * i + 6));
  }
  return out;
}

void PoseLecTrPipeline::set_lr(double lr) {
  if (optimizer_) optimizer_->set_lr(lr);
}

size_t PoseLecTrPipeline::nodes() const { return step_->stats().nodes; }

// ---------------------------------------------------------------------------------------------------------------
// BOP crops.

namespace {

using Clock = std::chrono::steady_clock;

// The square [centre - side/2, centre + side/2] resampled to size x size.
std::vector<float> crop_planar(const data::ImageU8& rgb, Eigen::Vector2d centre, double side, int size) {
  return resample_planar(rgb, centre.x() - side / 2, centre.y() - side / 2, side / size, side / size, size, size);
}

// The usable instances of the images `keys` of `split` (each scene's JSON files read once), cropped.
std::vector<PoseLecTrItem> load_items(const PoseLecTrTrainOptions& o, const std::string& split,
                                      const std::vector<BopImageKey>& keys, const bop::ModelsInfo& models) {
  std::vector<PoseLecTrItem> items;
  const int size = o.model.image_width;
  for_each_image(o.data, split, keys, [&](const bop::Scene& scene, const BopImageKey& key) {
    const auto& instances = scene.gt.at(key.im_id);
    const auto& infos = scene.gt_info.at(key.im_id);  // usable_images checked the scene has them
    std::shared_ptr<data::ImageU8> rgb;
    for (size_t k = 0; k < instances.size(); ++k) {
      const std::optional<std::array<int, 4>> box = usable_box(infos[k], o.min_visib_fract);
      if (!box) continue;
      if (!rgb) rgb = std::make_shared<data::ImageU8>(bop::read_rgb(bop::rgb_path(scene.dir, key.im_id)));
      PoseLecTrItem item;
      item.scene_id = key.scene_id;
      item.im_id = key.im_id;
      item.obj_id = instances[k].obj_id;
      item.gt = {instances[k].R_m2c, instances[k].t_m2c_m};
      item.K = scene.camera.at(key.im_id).K;
      item.crop_centre_px = {(*box)[0] + (*box)[2] / 2.0, (*box)[1] + (*box)[3] / 2.0};
      item.crop_side_px = o.crop_scale * std::max((*box)[2], (*box)[3]);
      auto model = models.find(item.obj_id);
      if (model == models.end() || !(model->second.diameter_m > 0))
        fail("poselectr: object {} of scene '{}' has no diameter in '{}'", item.obj_id, scene.dir,
             bop::models_info_path(o.data));
      item.diameter_m = model->second.diameter_m;
      item.translation_code =
          box_translation_code(item.gt.t_m, item.K, item.crop_centre_px, item.crop_side_px, item.diameter_m);
      item.example.image = crop_planar(*rgb, item.crop_centre_px, item.crop_side_px, size);
      if (o.crop_jitter > 0) item.rgb = rgb;
      items.push_back(std::move(item));
    }
  });
  return items;
}

// Distinct images of `items`.
size_t image_count(const std::vector<PoseLecTrItem>& items) {
  std::set<BopImageKey> keys;
  for (const PoseLecTrItem& it : items) keys.insert({it.scene_id, it.im_id});
  return keys.size();
}

}  // namespace

CropBox jittered_box(const PoseLecTrItem& item, double jitter, Rng& rng) {
  if (jitter <= 0) return item.box();
  const double scale = rng.uniform(1.0 - jitter, 1.0 + jitter);
  const Eigen::Vector2d shift(rng.uniform(-jitter, jitter), rng.uniform(-jitter, jitter));
  return {item.crop_centre_px + shift * item.crop_side_px, item.crop_side_px * scale};
}

Eigen::Matrix<double, 9, 1> PoseLecTrTargets::raw(const PoseLecTrItem& it, const CropBox& box) const {
  const Eigen::Matrix3d R = allocentric ? Eigen::Matrix3d(ray_rotation(it.K, box.centre_px).transpose() * it.gt.R)
                                        : it.gt.R;
  Eigen::Matrix<double, 9, 1> v;
  v << R.col(0), R.col(1), box_translation_code(it.gt.t_m, it.K, box.centre_px, box.side_px, it.diameter_m);
  return v;
}

PoseLecTrTargets PoseLecTrTargets::fit(const std::vector<PoseLecTrItem>& items, bool allocentric, double jitter,
                                       uint64_t seed, int draws) {
  PoseLecTrTargets t;
  t.allocentric = allocentric;
  std::vector<Eigen::Matrix<double, 9, 1>> raws;
  Rng rng(seed, "poselectr.target_scale");
  for (const auto& it : items)
    for (int k = 0; k < (jitter > 0 ? draws : 1); ++k) raws.push_back(t.raw(it, jittered_box(it, jitter, rng)));
  if (raws.empty()) return t;
  for (const auto& v : raws) t.mean += v;
  t.mean /= double(raws.size());
  t.std.setZero();
  for (const auto& v : raws) t.std += (v - t.mean).cwiseAbs2();
  t.std = (t.std / double(raws.size())).cwiseSqrt().cwiseMax(1e-6);
  return t;
}

std::array<float, 9> PoseLecTrTargets::encode(const PoseLecTrItem& item, const CropBox& box) const {
  const Eigen::Matrix<double, 9, 1> z = (raw(item, box) - mean).cwiseQuotient(std);
  std::array<float, 9> out;
  for (int k = 0; k < 9; ++k) out[size_t(k)] = float(z[k]);
  return out;
}

metrics::Pose PoseLecTrTargets::decode(const float* z, const PoseLecTrItem& it, const CropBox& box) const {
  std::array<float, 6> r6;
  for (int k = 0; k < 6; ++k) r6[size_t(k)] = float(double(z[k]) * std[k] + mean[k]);
  Eigen::Vector3d code;
  for (int k = 0; k < 3; ++k) code[k] = double(z[6 + k]) * std[6 + k] + mean[6 + k];
  Eigen::Matrix3d R = rotation_from_6d(r6.data());
  if (allocentric) R = ray_rotation(it.K, box.centre_px) * R;
  return {R, translation_from_box_code(code, it.K, box.centre_px, box.side_px, it.diameter_m)};
}

PoseLecTrExample jittered_example(const PoseLecTrItem& item, double jitter, int size, const PoseLecTrTargets& targets,
                                  Rng& rng) {
  if (jitter <= 0) return item.example;
  if (!item.rgb) fail("poselectr: crop jitter needs the whole image of scene {} image {}", item.scene_id, item.im_id);
  const CropBox box = jittered_box(item, jitter, rng);
  PoseLecTrExample out;
  out.image = crop_planar(*item.rgb, box.centre_px, box.side_px, size);
  out.target = targets.encode(item, box);
  return out;
}

PoseLecTrTrainResult train_poselectr(std::shared_ptr<Device> device, const PoseLecTrTrainOptions& o,
                                     const PoseLecTrCallbacks& cb) {
  auto say = [&](const std::string& m) {
    if (cb.message) cb.message(m);
  };
  const auto run_start = Clock::now();
  if (o.model.frames != 1)
    fail("poselectr: BOP training uses single frames (T = 1); the config has T = {}", o.model.frames);
  if (o.model.image_width != o.model.image_height)
    fail("poselectr: crops are square; the config's input is {}x{}", o.model.image_width, o.model.image_height);
  if (o.validation.scenes.empty() && !(o.validation.carve.fraction > 0))
    fail("poselectr: early stopping watches a validation split: give it a fraction of the training images or scenes");
  // Output directories first: a missing one should fail now, not after the first epoch.
  if (!o.out_dir.empty()) std::filesystem::create_directories(o.out_dir);
  if (!o.checkpoint.empty() && std::filesystem::path(o.checkpoint).has_parent_path())
    std::filesystem::create_directories(std::filesystem::path(o.checkpoint).parent_path());
  const bop::ModelsInfo models_info = bop::read_models_info(bop::models_info_path(o.data));
  // Only the training split is read here: the test split waits for the final evaluation.
  const BopSplits splits =
      split_bop_images(o.data, o.train_split, o.test_split, o.min_visib_fract, o.validation, "poselectr");
  std::vector<PoseLecTrItem> train = load_items(o, o.train_split, splits.train, models_info);
  if (o.max_train_items > 0 && train.size() > size_t(o.max_train_items)) train.resize(size_t(o.max_train_items));
  std::vector<PoseLecTrItem> val =
      evenly_spread(load_items(o, o.train_split, splits.val, models_info), size_t(o.max_val_items));
  if (train.empty()) fail("poselectr: no usable instances in '{}/{}'", o.data, o.train_split);
  if (val.empty()) fail("poselectr: no validation instances in '{}/{}'", o.data, o.train_split);
  const int batch = o.model.batch;
  if (int(train.size()) < batch) fail("poselectr: {} training instances, fewer than the batch {}", train.size(), batch);
  std::set<int> obj_ids;
  for (const auto* set : {&train, &val})
    for (const PoseLecTrItem& item : *set) obj_ids.insert(item.obj_id);
  const PoseObjects objects = load_pose_objects(o.data, obj_ids);

  // Standardize all nine targets (6D rotation, translation code) by the training set's mean and spread, so the
  // rotation's entries (spread ~0.1-0.4 for modest rotation ranges) weigh in the loss as much as the translation's.
  const PoseLecTrTargets targets = PoseLecTrTargets::fit(train, o.allocentric, o.crop_jitter, o.seed);
  for (auto& it : train) it.example.target = targets.encode(it, it.box());
  for (auto& it : val) it.rgb.reset();  // held-out crops are never jittered

  PoseLecTrTrainResult result;
  result.train_items = train.size();
  result.test_split = splits.test_split;
  auto estimate_of = [](const PoseLecTrItem& it, const metrics::Pose& pose) {
    return pose_estimate(it.scene_id, it.im_id, it.obj_id, pose);
  };

  // The baselines (trainers/bop_pose_common.h), fitted on the training crops, on `items`: the mean pose (its
  // estimates to `estimates` when given), and the box prior, what the model gives if it uses its crop's box and no
  // pixels.
  MeanPoseBaseline mean_pose;
  BoxPrior prior;
  for (const auto& it : train) {
    mean_pose.add(it.obj_id, it.gt);
    prior.add(it.obj_id, it.gt, it.translation_code);
  }
  auto score_baselines = [&](const std::vector<PoseLecTrItem>& items, const PoseObjects& known,
                             BopPoseSplitScores& scores, std::vector<bop::PoseEstimate>* estimates) {
    metrics::PoseEvaluator mean(known.models, known.config), box(known.models, known.config);
    for (const auto& it : items) {
      const metrics::Pose pose = mean_pose.predict(it.obj_id);
      mean.add(it.obj_id, it.gt, pose, it.K);
      if (estimates) estimates->push_back(estimate_of(it, pose));
      box.add(it.obj_id, it.gt, prior.predict(it.obj_id, it.K, it.crop_centre_px, it.crop_side_px, it.diameter_m),
              it.K);
    }
    scores.images = image_count(items);
    scores.instances = items.size();
    scores.mean_pose_report = mean.report();
    score_frames(mean, known, scores.mean_pose);
    score_frames(box, known, scores.box_prior);
  };
  score_baselines(val, objects, result.validation, nullptr);
  say(fmt::format(
      "poselectr: {} training and {} validation crops ({} of split {}) of {}x{} from {}; test: {} ({:.1f} s)",
      train.size(), val.size(),
      o.validation.scenes.empty() ? fmt::format("{:g}% of the images in chunks of {}",
                                                100 * o.validation.carve.fraction, o.validation.carve.chunk)
                                  : fmt::format("scenes {}", fmt::join(o.validation.scenes, ",")),
      o.train_split, o.model.image_width, o.model.image_height, o.data,
      splits.test_split ? "split " + o.test_split + ", read after training"
                        : fmt::format("{} training-split images carved out in chunks", splits.test.size()),
      seconds_since(run_start)));
  say(fmt::format("poselectr: validation baselines: mean pose {:.1f}% ADD(-S) < 0.1 d (median {:.3f} d), box prior "
                  "{:.1f}% (median {:.3f} d)",
                  100 * result.validation.mean_pose.add_accuracy, result.validation.mean_pose.add_error_median_d,
                  100 * result.validation.box_prior.add_accuracy, result.validation.box_prior.add_error_median_d));

  auto store = std::make_shared<ParameterStore>(o.seed);
  say("poselectr: building and compiling the training and evaluation steps");
  const auto compile_start = Clock::now();
  PoseLecTrPipeline trainer(device, store, o.model, true);
  PoseLecTrPipeline evaluator(device, store, o.model, false);
  say(fmt::format("poselectr: {} nodes per training step, compiled in {:.1f} s", trainer.nodes(),
                  seconds_since(compile_start)));

  // Scores the model on `items`; fills `report` and returns the per-object report (estimates when asked).
  auto evaluate = [&](const std::vector<PoseLecTrItem>& items, const PoseObjects& known, PoseLecTrEpochReport& report,
                      std::vector<bop::PoseEstimate>* estimates) {
    metrics::PoseEvaluator scoring(known.models, known.config);
    for (size_t first = 0; first < items.size(); first += size_t(batch)) {
      std::vector<const PoseLecTrExample*> b;  // the last batch repeats its last crop
      for (size_t i = 0; i < size_t(batch); ++i) b.push_back(&items[std::min(first + i, items.size() - 1)].example);
      evaluator.run(b);
      std::vector<float> pred = evaluator.predictions();
      for (size_t i = 0; i < size_t(batch) && first + i < items.size(); ++i) {
        const PoseLecTrItem& it = items[first + i];
        const metrics::Pose est = targets.decode(&pred[9 * i], it, it.box());
        scoring.add(it.obj_id, it.gt, est, it.K);
        if (estimates) estimates->push_back(estimate_of(it, est));
      }
    }
    score_frames(scoring, known, report);
    return scoring.report();
  };

  // Sec. 4.3: lr halved every epoch, early stopping on the validation median ADD(-S) error (continuous, so it sees
  // progress before the accuracy at 0.1 d moves).
  MultiplicativeLR schedule(o.model.lr, o.model.lr_decay_per_epoch);
  EarlyStopping stopping(o.model.early_stopping_patience, 0.0, MetricMode::Min);
  ShuffledOrder order(train.size(), o.seed, "poselectr.order");
  Rng jitter_rng(o.seed, "poselectr.crop_jitter");
  std::vector<PoseLecTrExample> jittered(size_t(o.crop_jitter > 0 ? batch : 0));
  const int steps_per_epoch = o.steps_per_epoch > 0 ? o.steps_per_epoch : std::max(1, int(train.size()) / batch);
  double train_seconds = 0;
  std::vector<float> best_weights;  // the selected epoch's parameters
  int steps_done = 0;
  for (int epoch = 0; epoch < o.model.epochs; ++epoch) {
    const auto epoch_start = Clock::now();
    trainer.set_lr(schedule.lr());
    double loss_sum = 0;
    for (int s = 0; s < steps_per_epoch; ++s) {
      std::vector<const PoseLecTrExample*> b;
      for (int i = 0; i < batch; ++i) {
        const PoseLecTrItem& item = train[order.next()];
        if (jittered.empty()) {
          b.push_back(&item.example);
        } else {
          jittered[size_t(i)] = jittered_example(item, o.crop_jitter, o.model.image_width, targets, jitter_rng);
          b.push_back(&jittered[size_t(i)]);
        }
      }
      float loss = trainer.run(b);
      if (!std::isfinite(loss)) fail("poselectr: loss became {} at epoch {} step {}", loss, epoch + 1, s + 1);
      result.losses.push_back(loss);
      loss_sum += loss;
      ++steps_done;
      if (cb.progress) cb.progress(epoch + 1, s + 1, steps_per_epoch, loss, (s + 1) / seconds_since(epoch_start));
    }
    train_seconds += seconds_since(epoch_start);
    PoseLecTrEpochReport report;
    report.epoch = epoch + 1;
    report.train_loss = loss_sum / steps_per_epoch;
    report.lr = schedule.lr();
    metrics::PoseReport full = evaluate(val, objects, report, nullptr);
    report.seconds = seconds_since(epoch_start);
    result.epochs.push_back(report);
    if (cb.epoch) cb.epoch(report);
    stopping.update(report.add_error_median_d);
    if (stopping.improved()) {
      result.best_epoch = epoch + 1;
      result.validation.model = report;
      result.validation.model_report = std::move(full);
      best_weights = store->snapshot();
      if (!o.checkpoint.empty())
        save_checkpoint(o.checkpoint, *store, trainer.optimizer(),
                        {.step = uint64_t(steps_done), .epoch = uint64_t(epoch + 1), .config_json = "{}", .extra = {}});
    }
    if (stopping.should_stop()) {
      say(fmt::format("poselectr: early stop after epoch {} (best {})", epoch + 1, result.best_epoch));
      break;
    }
    schedule.step();
  }
  result.seconds_per_step = steps_done ? train_seconds / steps_done : 0;
  if (best_weights.empty()) fail("poselectr: no epoch had a finite median validation ADD(-S) error");
  store->restore(best_weights);

  // The test split, read and scored once, with the selected epoch's weights.
  const std::vector<BopImageKey> test_keys =
      splits.test_split ? usable_images(o.data, o.test_split, o.min_visib_fract, "poselectr") : splits.test;
  std::vector<PoseLecTrItem> test =
      load_items(o, splits.test_split ? o.test_split : o.train_split, test_keys, models_info);
  if (o.max_test_items > 0 && test.size() > size_t(o.max_test_items)) test.resize(size_t(o.max_test_items));
  if (test.empty()) fail("poselectr: no test instances in '{}'", o.data);
  for (auto& it : test) it.rgb.reset();
  std::set<int> test_ids;
  for (const PoseLecTrItem& it : test) test_ids.insert(it.obj_id);
  const PoseObjects test_objects = load_pose_objects(o.data, test_ids);
  std::vector<bop::PoseEstimate> baseline_estimates;
  score_baselines(test, test_objects, result.test, &baseline_estimates);
  result.test.model_report = evaluate(test, test_objects, result.test.model, &result.estimates);
  result.test.model.epoch = result.best_epoch;
  if (!o.out_dir.empty()) {
    const std::filesystem::path dir(o.out_dir);
    bop::write_results_csv((dir / "poselectr_results.csv").string(), result.estimates);
    bop::write_results_csv((dir / "mean_pose_results.csv").string(), baseline_estimates);
    result.test.model_report.write_json((dir / "report.json").string());
    say(fmt::format("poselectr: wrote poselectr_results.csv, mean_pose_results.csv and report.json (the test) to {}{}",
                    o.out_dir, splits.test_split ? "" : " (the test crops come from the training split)"));
  }
  result.seconds = seconds_since(run_start);
  return result;
}

}  // namespace vkp
