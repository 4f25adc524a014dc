#include "trainers/bop_pose/poselectr.h"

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
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/bop_pose/common.h"
#include "trainers/common/schedules.h"
#include "trainers/common/sharded_eval.h"
#include "trainers/io/checkpoint.h"
#include "trainers/rmtrack/data.h"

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
  const Eigen::Matrix3d R =
      allocentric ? Eigen::Matrix3d(ray_rotation(it.K, box.centre_px).transpose() * it.gt.R) : it.gt.R;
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

namespace {

// One training run, as named steps: read the training split and fit the target standardization and the baselines,
// build the steps, run the epochs with early stopping, then read and score the test split once.
class PoseLecTrRun {
 public:
  PoseLecTrRun(std::shared_ptr<Device> device, const PoseLecTrTrainOptions& o, const PoseLecTrCallbacks& cb)
      : device_(std::move(device)), o_(o), cb_(cb), batch_(o.model.batch) {}

  PoseLecTrTrainResult run() {
    check_options();
    read_training_split();
    fit_baselines();
    build_steps();
    train_epochs();
    test();
    result_.seconds = seconds_since(run_start_);
    return std::move(result_);
  }

 private:
  void say(const std::string& m) const {
    if (cb_.message) cb_.message(m);
  }

  static bop::PoseEstimate estimate_of(const PoseLecTrItem& it, const metrics::Pose& pose) {
    return pose_estimate(it.scene_id, it.im_id, it.obj_id, pose);
  }

  // Everything that can be refused before any image is read; the output directories made (a missing one fails
  // now, not after the first epoch).
  void check_options() const {
    if (o_.model.frames != 1)
      fail("poselectr: BOP training uses single frames (T = 1); the config has T = {}", o_.model.frames);
    if (o_.model.image_width != o_.model.image_height)
      fail("poselectr: crops are square; the config's input is {}x{}", o_.model.image_width, o_.model.image_height);
    if (o_.validation.scenes.empty() && !(o_.validation.carve.fraction > 0))
      fail(
          "poselectr: early stopping watches a validation split: give it a fraction of the training images or "
          "scenes");
    if (!o_.out_dir.empty()) std::filesystem::create_directories(o_.out_dir);
    if (!o_.checkpoint.empty() && std::filesystem::path(o_.checkpoint).has_parent_path())
      std::filesystem::create_directories(std::filesystem::path(o_.checkpoint).parent_path());
  }

  // The training and validation crops (only the training split: the test split waits for the final evaluation),
  // with all nine targets (6D rotation, translation code) standardized by the training set's mean and spread, so
  // the rotation's entries (spread ~0.1-0.4 for modest rotation ranges) weigh in the loss as much as the
  // translation's.
  void read_training_split() {
    models_info_ = bop::read_models_info(bop::models_info_path(o_.data));
    splits_ = split_bop_images(o_.data, o_.train_split, o_.test_split, o_.min_visib_fract, o_.validation, "poselectr");
    train_ = load_items(o_, o_.train_split, splits_.train, models_info_);
    if (o_.max_train_items > 0 && train_.size() > size_t(o_.max_train_items)) train_.resize(size_t(o_.max_train_items));
    val_ = evenly_spread(load_items(o_, o_.train_split, splits_.val, models_info_), size_t(o_.max_val_items));
    if (train_.empty()) fail("poselectr: no usable instances in '{}/{}'", o_.data, o_.train_split);
    if (val_.empty()) fail("poselectr: no validation instances in '{}/{}'", o_.data, o_.train_split);
    if (batch_ % World::get().size() != 0)
      fail("poselectr: batch {} (the global batch) does not divide among {} ranks", batch_, World::get().size());
    if (int(train_.size()) < batch_)
      fail("poselectr: {} training instances, fewer than the batch {}", train_.size(), batch_);
    std::set<int> obj_ids;
    for (const auto* set : {&train_, &val_})
      for (const PoseLecTrItem& item : *set) obj_ids.insert(item.obj_id);
    objects_ = load_pose_objects(o_.data, obj_ids);
    targets_ = PoseLecTrTargets::fit(train_, o_.allocentric, o_.crop_jitter, o_.seed);
    for (auto& it : train_) it.example.target = targets_.encode(it, it.box());
    for (auto& it : val_) it.rgb.reset();  // held-out crops are never jittered
    result_.train_items = train_.size();
    result_.test_split = splits_.test_split;
  }

  // The baselines (trainers/bop_pose/common.h), fitted on the training crops and scored on the validation crops.
  void fit_baselines() {
    for (const auto& it : train_) {
      mean_pose_.add(it.obj_id, it.gt);
      prior_.add(it.obj_id, it.gt, it.translation_code);
    }
    score_baselines(val_, objects_, result_.validation, nullptr);
    say(fmt::format(
        "poselectr: {} training and {} validation crops ({} of split {}) of {}x{} from {}; test: {} ({:.1f} s)",
        train_.size(), val_.size(),
        o_.validation.scenes.empty() ? fmt::format("{:g}% of the images in chunks of {}",
                                                   100 * o_.validation.carve.fraction, o_.validation.carve.chunk)
                                     : fmt::format("scenes {}", fmt::join(o_.validation.scenes, ",")),
        o_.train_split, o_.model.image_width, o_.model.image_height, o_.data,
        splits_.test_split ? "split " + o_.test_split + ", read after training"
                           : fmt::format("{} training-split images carved out in chunks", splits_.test.size()),
        seconds_since(run_start_)));
    say(validation_baselines_line("poselectr", result_.validation, ""));
  }

  // The mean pose (its estimates to `estimates` when given) and the box prior, what the model gives if it uses its
  // crop's box and no pixels, on `items`.
  void score_baselines(const std::vector<PoseLecTrItem>& items, const PoseObjects& known, BopPoseSplitScores& scores,
                       std::vector<bop::PoseEstimate>* estimates) const {
    metrics::PoseEvaluator mean(known.models, known.config), box(known.models, known.config);
    for (const auto& it : items) {
      const metrics::Pose pose = mean_pose_.predict(it.obj_id);
      mean.add(it.obj_id, it.gt, pose, it.K);
      if (estimates) estimates->push_back(estimate_of(it, pose));
      box.add(it.obj_id, it.gt, prior_.predict(it.obj_id, it.K, it.crop_centre_px, it.crop_side_px, it.diameter_m),
              it.K);
    }
    scores.images = image_count(items);
    scores.instances = items.size();
    scores.mean_pose_report = mean.report();
    score_frames(mean, known, scores.mean_pose);
    score_frames(box, known, scores.box_prior);
  }

  void build_steps() {
    store_ = std::make_shared<ParameterStore>(o_.seed);
    say("poselectr: building and compiling the training and evaluation steps");
    const auto compile_start = Clock::now();
    // Data-parallel: each rank's training step takes its share of the global batch.
    PoseLecTrConfig per_rank = o_.model;
    per_rank.batch = batch_ / World::get().size();
    trainer_ = std::make_unique<PoseLecTrPipeline>(device_, store_, per_rank, true);
    evaluator_ = std::make_unique<PoseLecTrPipeline>(device_, store_, o_.model, false);
    say(fmt::format("poselectr: {:.2f} M parameters, {} nodes per training step, compiled in {:.1f} s",
                    double(store_->total_floats()) / 1e6, trainer_->nodes(), seconds_since(compile_start)));
  }

  // Scores the model on `items`; fills `report` and returns the per-object report (estimates when asked).
  metrics::PoseReport evaluate(const std::vector<PoseLecTrItem>& items, const PoseObjects& known,
                               BopPoseEpochReport& report, std::vector<bop::PoseEstimate>* estimates) {
    metrics::PoseEvaluator scoring(known.models, known.config);
    const size_t B = size_t(batch_), batches = (items.size() + B - 1) / B;
    // Data-parallel: each rank predicts every ranks-th batch; every rank scores them all.
    const std::vector<std::vector<float>> predictions = sharded_batches(batches, "poselectr predictions", [&](size_t k) {
      std::vector<const PoseLecTrExample*> b;  // the last batch repeats its last crop
      for (size_t i = 0; i < B; ++i) b.push_back(&items[std::min(k * B + i, items.size() - 1)].example);
      evaluator_->run(b);
      return evaluator_->predictions();
    });
    for (size_t first = 0, k = 0; first < items.size(); first += B, ++k) {
      const std::vector<float>& pred = predictions[k];
      for (size_t i = 0; i < B && first + i < items.size(); ++i) {
        const PoseLecTrItem& it = items[first + i];
        const metrics::Pose est = targets_.decode(&pred[9 * i], it, it.box());
        scoring.add(it.obj_id, it.gt, est, it.K);
        if (estimates) estimates->push_back(estimate_of(it, est));
      }
    }
    score_frames(scoring, known, report);
    return scoring.report();
  }

  // Sec. 4.3: lr halved every epoch, early stopping on the validation median ADD(-S) error (run_bop_epochs); the
  // best epoch's weights written to the checkpoint when asked, and left in the store.
  void train_epochs() {
    MultiplicativeLR schedule(o_.model.lr, o_.model.lr_decay_per_epoch);
    ShuffledOrder order(train_.size(), o_.seed, "poselectr.order");
    Rng jitter_rng(o_.seed, "poselectr.crop_jitter");
    std::vector<PoseLecTrExample> jittered(size_t(o_.crop_jitter > 0 ? batch_ : 0));
    // A training batch: the next crops in the shuffled order, each re-cropped with jitter when asked. Every rank
    // draws the whole global batch (the same order and jitter) and keeps the crops at its positions.
    const World& world = World::get();
    auto next_batch = [&] {
      std::vector<const PoseLecTrExample*> b;
      for (int i = 0; i < batch_; ++i) {
        const PoseLecTrItem& item = train_[order.next()];
        const PoseLecTrExample* example = &item.example;
        if (!jittered.empty()) {
          jittered[size_t(i)] = jittered_example(item, o_.crop_jitter, o_.model.image_width, targets_, jitter_rng);
          example = &jittered[size_t(i)];
        }
        if (i % world.size() == world.rank()) b.push_back(example);
      }
      return b;
    };
    result_.take(run_bop_epochs(
        {.who = "poselectr",
         .epochs = o_.model.epochs,
         .steps_per_epoch = o_.steps_per_epoch > 0 ? o_.steps_per_epoch : std::max(1, int(train_.size()) / batch_),
         .patience = o_.model.early_stopping_patience,
         .begin_epoch =
             [&](int epoch) {
               if (epoch > 0) schedule.step();
               trainer_->set_lr(schedule.lr());
               return schedule.lr();
             },
         .train_step = [&](int, int) { return trainer_->run(next_batch()); },
         .validate = [&](BopPoseEpochReport& report) { return evaluate(val_, objects_, report, nullptr); },
         .on_best =
             [&](int epoch, int steps_done) {
               if (o_.checkpoint.empty() || !world.root()) return;
               save_checkpoint(
                   o_.checkpoint, *store_, trainer_->optimizer(),
                   {.step = uint64_t(steps_done), .epoch = uint64_t(epoch + 1), .config_json = "{}", .extra = {}});
             }},
        *store_, cb_));
  }

  // The test split, read and scored once with the selected epoch's weights, next to the baselines; the outputs.
  void test() {
    const std::vector<BopImageKey> test_keys =
        splits_.test_split ? usable_images(o_.data, o_.test_split, o_.min_visib_fract, "poselectr") : splits_.test;
    std::vector<PoseLecTrItem> test =
        load_items(o_, splits_.test_split ? o_.test_split : o_.train_split, test_keys, models_info_);
    if (o_.max_test_items > 0 && test.size() > size_t(o_.max_test_items)) test.resize(size_t(o_.max_test_items));
    if (test.empty()) fail("poselectr: no test instances in '{}'", o_.data);
    for (auto& it : test) it.rgb.reset();
    std::set<int> test_ids;
    for (const PoseLecTrItem& it : test) test_ids.insert(it.obj_id);
    const PoseObjects test_objects = load_pose_objects(o_.data, test_ids);
    std::vector<bop::PoseEstimate> baseline_estimates;
    score_baselines(test, test_objects, result_.test, &baseline_estimates);
    result_.test.model_report = evaluate(test, test_objects, result_.test.model, &result_.estimates);
    result_.test.model.epoch = result_.best_epoch;
    if (!o_.out_dir.empty() && World::get().root())
      say(write_bop_pose_outputs(o_.out_dir, "poselectr", result_.estimates, baseline_estimates,
                                 result_.test.model_report) +
          (splits_.test_split ? "" : " (the test crops come from the training split)"));
  }

  const Clock::time_point run_start_ = Clock::now();
  std::shared_ptr<Device> device_;
  const PoseLecTrTrainOptions& o_;
  const PoseLecTrCallbacks& cb_;
  const int batch_;
  bop::ModelsInfo models_info_;
  BopSplits splits_;
  std::vector<PoseLecTrItem> train_, val_;
  PoseObjects objects_;
  PoseLecTrTargets targets_;
  MeanPoseBaseline mean_pose_;
  BoxPrior prior_;
  std::shared_ptr<ParameterStore> store_;
  std::unique_ptr<PoseLecTrPipeline> trainer_, evaluator_;
  PoseLecTrTrainResult result_;
};

}  // namespace

PoseLecTrTrainResult train_poselectr(std::shared_ptr<Device> device, const PoseLecTrTrainOptions& o,
                                     const PoseLecTrCallbacks& cb) {
  return PoseLecTrRun(std::move(device), o, cb).run();
}

}  // namespace vkp
