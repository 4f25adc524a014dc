#include "trainers/bop_pose/stpose.h"

#include <fmt/ranges.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <set>
#include <sstream>

#include "data/bop.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/reduce.h"
#include "layers/optimizers.h"
#include "layers/pose_geometry.h"
#include "layers/position_embedding.h"
#include "runtime/clock.h"
#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/parameters.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/common/schedules.h"
#include "trainers/common/sharded_eval.h"
#include "trainers/rmtrack/data.h"

namespace vkp {

// ---------------------------------------------------------------------------------------------------------------
// The compiled step.

STPosePipeline::STPosePipeline(std::shared_ptr<Device> device, std::shared_ptr<ParameterStore> store,
                               const STPoseConfig& config, bool training)
    : config_(config), training_(training) {
  graph_ = std::make_unique<Graph>(std::move(device), Graph::Mode::Capture, std::move(store));
  Graph& g = *graph_;
  g.training = training;
  const int64_t b = config.batch, q = config.queries;
  inputs_.image = g.input("image", {b, 3, config.image_height, config.image_width});
  inputs_.boxes = g.input("boxes", {b, q, 4});
  inputs_.box_embedding = g.input("box_embedding", {b, q, 2 * config.hidden});
  inputs_.query_mask = g.input("query_mask", {b, q});
  if (config.class_specific) inputs_.class_onehot = g.input("class_onehot", {b, q, config.classes});
  outputs_ = build_stpose(g, inputs_, config);
  g.retain(outputs_.translation.back());
  g.retain(outputs_.rotation.back());
  if (training) {
    target_t_ = g.input("target_translation", {b, q, 3});
    target_R_ = g.input("target_rotation", {b, q, 3, 3});
    weight_ = g.input("query_weight", {b, q});  // 1 / (real queries of the batch) on real queries, 0 on padding
    // PoET's loss, summed over the decoder layers.
    // Metres: PoET's distance in metres. Box code: the distance of the standardized code (its axes have unlike
    // units and spreads), the target uploaded standardized.
    const bool box_code = config.translation == STPoseTranslation::BoxCode;
    for (size_t l = 0; l < outputs_.translation.size(); ++l) {
      Tensor predicted = box_code ? outputs_.translation_z[l] : outputs_.translation[l];
      Tensor t = sum(mul(euclidean_distance(predicted, target_t_), weight_));
      Tensor r = sum(mul(geodesic_angle(outputs_.rotation[l], target_R_), weight_));
      Tensor layer = add(scale(t, float(config.translation_loss_weight)), scale(r, float(config.rotation_loss_weight)));
      loss_ = loss_.valid() ? add(loss_, layer) : layer;
    }
    g.backward(loss_);
    optimizer_ = std::make_unique<Optimizer>(
        g, OptimizerConfig{.kind = OptimizerKind::AdamW,
                           .lr = config.lr,
                           .weight_decay = config.weight_decay,
                           .groups = {ParamGroup{.parameters = stpose_trainable_parameters(g, config)}},
                           .clip_grad_norm = config.clip_grad_norm});
  }
  step_ = std::make_unique<CompiledStep>(g.compile(false));
}

STPosePipeline::~STPosePipeline() = default;

float STPosePipeline::run(const std::vector<STPoseQueries>& batch) {
  const size_t b = size_t(config_.batch), q = size_t(config_.queries), h = size_t(config_.hidden);
  const size_t image_floats = size_t(3 * config_.image_height * config_.image_width);
  if (batch.size() != b) fail("stpose: a step takes {} images, got {}", b, batch.size());
  std::vector<float> image(b * image_floats), boxes(b * q * 4, 0.0f), mask(b * q, 0.0f), weight(b * q, 0.0f);
  std::vector<float> onehot(config_.class_specific ? b * q * size_t(config_.classes) : 0, 0.0f);
  std::vector<float> target_t(b * q * 3, 0.0f), target_R(b * q * 9, 0.0f);
  size_t real = 0;
  for (size_t i = 0; i < b; ++i) {
    const STPoseImage& im = *batch[i].image;
    if (im.image.size() != image_floats)
      fail("stpose: image {}/{} has {} floats, the model takes 3 x {} x {}", im.scene_id, im.im_id, im.image.size(),
           config_.image_height, config_.image_width);
    std::copy(im.image.begin(), im.image.end(), image.begin() + ptrdiff_t(i * image_floats));
    const size_t n = std::min(q, batch[i].boxes.size());
    for (size_t j = 0; j < q; ++j) {
      // Padded queries get a harmless box (the whole image) and no weight.
      const std::array<float, 4> box = j < n ? batch[i].boxes[j] : std::array<float, 4>{0.5f, 0.5f, 1.0f, 1.0f};
      std::copy(box.begin(), box.end(), boxes.begin() + ptrdiff_t((i * q + j) * 4));
      if (j >= n) continue;
      const STPoseInstance& inst = im.instances[j];
      mask[i * q + j] = 1.0f;
      ++real;
      if (config_.class_specific) onehot[(i * q + j) * size_t(config_.classes) + size_t(inst.class_index)] = 1.0f;
      const Eigen::Vector3d t = stpose_translation_target(config_.translation, im, inst, batch[i].boxes[j]);
      for (int r = 0; r < 3; ++r) {
        target_t[(i * q + j) * 3 + size_t(r)] =
            config_.translation == STPoseTranslation::BoxCode
                ? float((t[r] - config_.translation_mean[size_t(r)]) / config_.translation_std[size_t(r)])
                : float(t[r]);
        for (int c = 0; c < 3; ++c) target_R[(i * q + j) * 9 + size_t(3 * r + c)] = float(inst.gt.R(r, c));
      }
    }
  }
  // The loss is the mean over the batch's queries. Data-parallel, over the global batch's: each rank weighs its
  // queries by ranks / (all ranks' queries), so the mean of the ranks' losses (and gradients) is the global batch's
  // even when the ranks' images hold different numbers of objects.
  double weight_sum = double(real);
  World& world = World::get();
  if (training_ && world.distributed()) {
    world.sum(&weight_sum, 1, "counting the global batch's queries");
    weight_sum /= double(world.size());
  }
  if (weight_sum == 0) fail("stpose: a batch without a single object query");
  for (size_t k = 0; k < b * q; ++k) weight[k] = float(double(mask[k]) / weight_sum);
  step_->upload(inputs_.image, image);
  step_->upload(inputs_.boxes, boxes);
  step_->upload(inputs_.box_embedding, sine_box_embedding(boxes, int64_t(h) / 2));
  step_->upload(inputs_.query_mask, mask);
  if (config_.class_specific) step_->upload(inputs_.class_onehot, onehot);
  if (training_) {
    step_->upload(target_t_, target_t);
    step_->upload(target_R_, target_R);
    step_->upload(weight_, weight);
  }
  step_->run();
  last_batch_ = batch;
  return training_ ? step_->read_scalar(loss_) : 0.0f;
}

std::vector<std::vector<metrics::Pose>> STPosePipeline::poses() const {
  std::vector<float> t = step_->read(outputs_.translation.back()), R = step_->read(outputs_.rotation.back());
  const size_t b = size_t(config_.batch), q = size_t(config_.queries);
  std::vector<std::vector<metrics::Pose>> out(b, std::vector<metrics::Pose>(q));
  for (size_t i = 0; i < b; ++i)
    for (size_t j = 0; j < q; ++j) {
      metrics::Pose& p = out[i][j];
      for (int r = 0; r < 3; ++r) {
        p.t_m[r] = t[(i * q + j) * 3 + size_t(r)];
        for (int c = 0; c < 3; ++c) p.R(r, c) = R[(i * q + j) * 9 + size_t(3 * r + c)];
      }
      const STPoseQueries& queries = last_batch_[i];
      if (j < std::min(queries.boxes.size(), queries.image->instances.size()))
        p.t_m = stpose_translation_from_target(config_.translation, p.t_m, *queries.image, queries.image->instances[j],
                                               queries.boxes[j]);
    }
  return out;
}

QuerySquare query_square(const std::array<float, 4>& box, const STPoseImage& im) {
  return {Eigen::Vector2d(box[0] * im.width_px, box[1] * im.height_px),
          std::max(double(box[2]) * im.width_px, double(box[3]) * im.height_px)};
}

Eigen::Vector3d stpose_translation_target(STPoseTranslation kind, const STPoseImage& im, const STPoseInstance& inst,
                                          const std::array<float, 4>& box) {
  if (kind == STPoseTranslation::Metres) return inst.gt.t_m;
  if (!(inst.diameter_m > 0))
    fail("stpose: object {} in image {}/{} has diameter {} m; the box-code translation needs the object's diameter",
         inst.obj_id, im.scene_id, im.im_id, inst.diameter_m);
  const QuerySquare sq = query_square(box, im);
  return box_translation_code(inst.gt.t_m, im.K, sq.centre_px, sq.side_px, inst.diameter_m);
}

Eigen::Vector3d stpose_translation_from_target(STPoseTranslation kind, const Eigen::Vector3d& target,
                                               const STPoseImage& im, const STPoseInstance& inst,
                                               const std::array<float, 4>& box) {
  if (kind == STPoseTranslation::Metres) return target;
  const QuerySquare sq = query_square(box, im);
  return translation_from_box_code(target, im.K, sq.centre_px, sq.side_px, inst.diameter_m);
}

size_t STPosePipeline::nodes() const { return step_->stats().nodes; }

const char* stpose_box_source_name(STPoseBoxSource s) {
  switch (s) {
    case STPoseBoxSource::GroundTruth: return "gt";
    case STPoseBoxSource::Jittered: return "jitter";
    case STPoseBoxSource::Detector: return "detector";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------------------------
// BOP images.

namespace {

using Clock = std::chrono::steady_clock;

// The images `keys` of `split` (each scene's JSON files read once), with at most max_instances usable instances.
std::vector<STPoseImage> load_images(const STPoseTrainOptions& o, const std::string& split,
                                     const std::vector<BopImageKey>& keys, int max_instances) {
  std::vector<STPoseImage> images;
  for_each_image(o.data, split, keys, [&](const bop::Scene& scene, const BopImageKey& key) {
    const auto& instances = scene.gt.at(key.im_id);
    const auto& infos = scene.gt_info.at(key.im_id);  // usable_images checked the scene has them
    STPoseImage im;
    im.scene_id = key.scene_id;
    im.im_id = key.im_id;
    im.K = scene.camera.at(key.im_id).K;
    for (size_t k = 0; k < instances.size() && int(im.instances.size()) < max_instances; ++k) {
      const std::optional<std::array<int, 4>> box = usable_box(infos[k], o.min_visib_fract);
      if (!box) continue;
      im.instances.push_back({instances[k].obj_id,
                              0,
                              0.0,
                              {instances[k].R_m2c, instances[k].t_m2c_m},
                              {double((*box)[0]), double((*box)[1]), double((*box)[2]), double((*box)[3])}});
    }
    const data::ImageU8 rgb = bop::read_rgb(bop::rgb_path(scene.dir, key.im_id));
    im.width_px = rgb.width, im.height_px = rgb.height;
    im.image = resample_planar(rgb, 0, 0, double(rgb.width) / o.model.image_width,
                               double(rgb.height) / o.model.image_height, o.model.image_width, o.model.image_height);
    images.push_back(std::move(im));
  });
  return images;
}

// The detector file: (scene, image, object) -> the highest-scoring box in pixels.
std::map<std::array<int, 3>, std::array<double, 4>> read_detector_boxes(const std::string& path) {
  std::ifstream in(path);
  if (!in) fail("stpose: cannot read the detector boxes '{}'", path);
  std::map<std::array<int, 3>, std::pair<double, std::array<double, 4>>> best;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || !(std::isdigit(static_cast<unsigned char>(line[0])))) continue;  // header, blank
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream fields(line);
    std::array<int, 3> key{};
    std::array<double, 4> box{};
    double score = 1.0;
    if (!(fields >> key[0] >> key[1] >> key[2] >> box[0] >> box[1] >> box[2] >> box[3]))
      fail("stpose: '{}' line {}: expected scene_id,im_id,obj_id,x,y,w,h[,score]", path, line_no);
    fields >> score;
    auto it = best.find(key);
    if (it == best.end() || score > it->second.first) best[key] = {score, box};
  }
  std::map<std::array<int, 3>, std::array<double, 4>> out;
  for (const auto& [key, entry] : best) out[key] = entry.second;
  return out;
}

std::array<float, 4> normalized_box(const std::array<double, 4>& px, const STPoseImage& im) {
  return {float((px[0] + px[2] / 2) / im.width_px), float((px[1] + px[3] / 2) / im.height_px),
          float(px[2] / im.width_px), float(px[3] / im.height_px)};
}

// Every instance of `images` with its ground-truth box as the query.
std::vector<STPoseQueries> ground_truth_queries(const std::vector<STPoseImage>& images) {
  std::vector<STPoseQueries> out;
  for (const STPoseImage& im : images) {
    STPoseQueries q{&im, {}};
    for (const STPoseInstance& inst : im.instances) q.boxes.push_back(normalized_box(inst.box_px, im));
    out.push_back(std::move(q));
  }
  return out;
}

// What a split's images come from, for the messages.
std::string describe_validation(const BopValidation& v) {
  if (!v.scenes.empty()) return fmt::format("scenes {}", fmt::join(v.scenes, ","));
  return fmt::format("{:g}% in chunks of {} images", 100 * v.carve.fraction, v.carve.chunk);
}

// One training run, as named steps: read the training split, fit the baselines and the translation standardization,
// build the steps, run the epochs, then read and score the test split once.
class STPoseRun {
 public:
  STPoseRun(std::shared_ptr<Device> device, const STPoseTrainOptions& o, const BopPoseCallbacks& cb)
      : device_(std::move(device)), o_(o), cb_(cb), model_(o.model), batch_(o.model.batch) {}

  STPoseTrainResult run() {
    check_options();
    read_training_split();
    fit_baselines_and_standardization();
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

  // Everything that can be refused before any image is read.
  void check_options() {
    if (!o_.out_dir.empty()) std::filesystem::create_directories(o_.out_dir);
    if (o_.validation.scenes.empty() && !(o_.validation.carve.fraction > 0))
      fail("stpose: the epoch is selected on a validation split: give it a fraction of the training images or scenes");
    // The detector's boxes of the test images, read now so that a bad file fails before training; used at the end.
    if (o_.boxes == STPoseBoxSource::Detector) {
      if (o_.detector_boxes.empty()) fail("stpose: box source 'detector' needs a detector box file");
      detected_ = read_detector_boxes(o_.detector_boxes);
    }
  }

  // The training and validation images (only the training split: the test split waits for the final evaluation),
  // the object classes, and each instance's class and diameter.
  void read_training_split() {
    const int max_q = int(o_.model.queries);
    splits_ = split_bop_images(o_.data, o_.train_split, o_.test_split, o_.min_visib_fract, o_.validation, "stpose");
    std::vector<BopImageKey> train_keys = splits_.train;
    if (o_.max_train_images > 0 && train_keys.size() > size_t(o_.max_train_images))
      train_keys.resize(size_t(o_.max_train_images));
    train_ = load_images(o_, o_.train_split, train_keys, max_q);
    val_ = load_images(o_, o_.train_split, evenly_spread(splits_.val, size_t(o_.max_val_images)), max_q);
    if (batch_ % World::get().size() != 0)
      fail("stpose: batch {} (the global batch) does not divide among {} ranks", batch_, World::get().size());
    if (int(train_.size()) < batch_) fail("stpose: {} training images, fewer than the batch {}", train_.size(), batch_);
    // Object classes: the ids of the training split's instances, ascending.
    std::set<int> obj_ids;
    for (const auto* set : {&train_, &val_})
      for (const STPoseImage& im : *set)
        for (const STPoseInstance& inst : im.instances) obj_ids.insert(inst.obj_id);
    objects_ = load_pose_objects(o_.data, obj_ids);
    for (int id : obj_ids) class_of_.emplace(id, int(class_of_.size()));
    model_.classes = int64_t(class_of_.size());
    annotate(train_, objects_);
    annotate(val_, objects_);
    if (val_.empty())
      fail("stpose: no validation images in '{}/{}' ({})", o_.data, o_.train_split, describe_validation(o_.validation));
    val_queries_ = ground_truth_queries(val_);
    result_.train_images = train_.size();
    result_.test_split = splits_.test_split;
  }

  // Each instance's class and diameter; an object the training split never shows has no class-specific head, so
  // its instances are dropped (and counted).
  size_t annotate(std::vector<STPoseImage>& images, const PoseObjects& known) const {
    std::map<int, double> diameter;
    for (const metrics::ObjectModel& m : known.models) diameter[m.obj_id] = m.diameter_m;
    size_t dropped = 0;
    for (STPoseImage& im : images)
      dropped += std::erase_if(im.instances, [&](STPoseInstance& inst) {
        auto c = class_of_.find(inst.obj_id);
        if (c == class_of_.end() && model_.class_specific) return true;
        inst.class_index = c == class_of_.end() ? 0 : c->second;
        inst.diameter_m = diameter.at(inst.obj_id);
        return false;
      });
    std::erase_if(images, [](const STPoseImage& im) { return im.instances.empty(); });
    return dropped;
  }

  // The mean-pose baseline and the box prior, and the translation head's standardization, from the training
  // instances' targets in their ground-truth boxes; the baselines scored on the validation split.
  void fit_baselines_and_standardization() {
    Eigen::Vector3d t_mean = Eigen::Vector3d::Zero(), t_var = Eigen::Vector3d::Zero();
    size_t train_instances = 0;
    auto target_of = [&](const STPoseImage& im, const STPoseInstance& inst) {
      return stpose_translation_target(model_.translation, im, inst, normalized_box(inst.box_px, im));
    };
    for (const STPoseImage& im : train_)
      for (const STPoseInstance& inst : im.instances) {
        t_mean += target_of(im, inst);
        ++train_instances;
        mean_pose_.add(inst.obj_id, inst.gt);
        prior_.add(inst.obj_id, inst.gt,
                   stpose_translation_target(STPoseTranslation::BoxCode, im, inst, normalized_box(inst.box_px, im)));
      }
    t_mean /= double(train_instances);
    for (const STPoseImage& im : train_)
      for (const STPoseInstance& inst : im.instances) t_var += (target_of(im, inst) - t_mean).cwiseAbs2();
    const Eigen::Vector3d t_std = (t_var / double(train_instances)).cwiseSqrt().cwiseMax(1e-3);
    for (int k = 0; k < 3; ++k) {
      model_.translation_mean[size_t(k)] = float(t_mean[k]);
      model_.translation_std[size_t(k)] = float(t_std[k]);
    }
    score_baselines(val_queries_, objects_, result_.validation, nullptr);
    say(fmt::format(
        "stpose: {} training images ({} instances), {} validation images ({} instances; {} of split {}) at {}x{} "
        "from {}; test: {} ({:.1f} s)",
        train_.size(), train_instances, val_.size(), result_.validation.instances, describe_validation(o_.validation),
        o_.train_split, model_.image_width, model_.image_height, o_.data,
        splits_.test_split ? "split " + o_.test_split + ", read after training"
                           : fmt::format("{} training-split images carved out in chunks", splits_.test.size()),
        seconds_since(run_start_)));
    say(validation_baselines_line("stpose", result_.validation,
                                  " (mean rotation and box translation code in each query's box)"));
  }

  // The two baselines on `queries`' instances; the box prior's translation code is taken in each query's square.
  // The mean pose's estimates go to `estimates` when given.
  void score_baselines(const std::vector<STPoseQueries>& queries, const PoseObjects& known, BopPoseSplitScores& scores,
                       std::vector<bop::PoseEstimate>* estimates) const {
    metrics::PoseEvaluator mean(known.models, known.config), box(known.models, known.config);
    scores.images = queries.size();
    for (const STPoseQueries& q : queries)
      for (size_t j = 0; j < q.image->instances.size(); ++j) {
        const STPoseInstance& inst = q.image->instances[j];
        const metrics::Pose pose = mean_pose_.predict(inst.obj_id);
        mean.add(inst.obj_id, inst.gt, pose, q.image->K);
        if (estimates) estimates->push_back(pose_estimate(q.image->scene_id, q.image->im_id, inst.obj_id, pose));
        const QuerySquare sq = query_square(q.boxes[j], *q.image);
        box.add(inst.obj_id, inst.gt,
                prior_.predict(inst.obj_id, q.image->K, sq.centre_px, sq.side_px, inst.diameter_m), q.image->K);
        ++scores.instances;
      }
    scores.mean_pose_report = mean.report();
    score_frames(mean, known, scores.mean_pose);
    score_frames(box, known, scores.box_prior);
  }

  void build_steps() {
    store_ = std::make_shared<ParameterStore>(o_.seed);
    say("stpose: building and compiling the training and evaluation steps");
    const auto compile_start = Clock::now();
    // Data-parallel: each rank's training step takes its share of the global batch.
    STPoseConfig per_rank = model_;
    per_rank.batch = batch_ / World::get().size();
    trainer_ = std::make_unique<STPosePipeline>(device_, store_, per_rank, true);
    evaluator_ = std::make_unique<STPosePipeline>(device_, store_, model_, false);
    result_.tokens = trainer_->outputs().tokens;
    result_.kept_tokens = trainer_->outputs().kept_tokens;
    say(fmt::format(
        "stpose: {} tokens per image over 4 levels, {} updated per encoder layer; {:.2f} M parameters, {} nodes per "
        "training step, compiled in {:.1f} s",
        result_.tokens, result_.kept_tokens, double(store_->total_floats()) / 1e6, trainer_->nodes(),
        seconds_since(compile_start)));
  }

  // Scores the model on `queries`; fills `report` and returns the per-object report (estimates when asked).
  metrics::PoseReport evaluate(const std::vector<STPoseQueries>& queries, const PoseObjects& known,
                               BopPoseEpochReport& report, std::vector<bop::PoseEstimate>* estimates) {
    metrics::PoseEvaluator scoring(known.models, known.config);
    const size_t B = size_t(batch_), batches = (queries.size() + B - 1) / B;
    // Data-parallel: each rank estimates every ranks-th batch, as per image its pose count then R and t (12 floats
    // each); every rank scores them all.
    const std::vector<std::vector<float>> estimated = sharded_batches(batches, "stpose poses", [&](size_t k) {
      std::vector<STPoseQueries> b;  // the last batch repeats its last image
      for (size_t i = 0; i < B; ++i) b.push_back(queries[std::min(k * B + i, queries.size() - 1)]);
      evaluator_->run(b);
      std::vector<float> packed;
      for (const std::vector<metrics::Pose>& image : evaluator_->poses()) {
        packed.push_back(float(image.size()));
        for (const metrics::Pose& p : image) {
          for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) packed.push_back(float(p.R(r, c)));
          for (int r = 0; r < 3; ++r) packed.push_back(float(p.t_m[r]));
        }
      }
      return packed;
    });
    for (size_t first = 0, k = 0; first < queries.size(); first += B, ++k) {
      std::vector<std::vector<metrics::Pose>> poses;
      for (size_t at = 0; at < estimated[k].size();) {
        poses.emplace_back(size_t(estimated[k][at++]));
        for (metrics::Pose& p : poses.back()) {
          for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) p.R(r, c) = estimated[k][at++];
          for (int r = 0; r < 3; ++r) p.t_m[r] = estimated[k][at++];
        }
      }
      for (size_t i = 0; i < B && first + i < queries.size(); ++i) {
        const STPoseImage& im = *queries[first + i].image;
        for (size_t j = 0; j < im.instances.size(); ++j) {
          const STPoseInstance& inst = im.instances[j];
          scoring.add(inst.obj_id, inst.gt, poses[i][j], im.K);
          if (estimates) estimates->push_back(pose_estimate(im.scene_id, im.im_id, inst.obj_id, poses[i][j]));
        }
      }
    }
    score_frames(scoring, known, report);
    return scoring.report();
  }

  // A training batch: the next images in the shuffled order, one query per instance box, jittered as PoET trains.
  // Every rank draws the whole global batch (the same order and jitter) and keeps the images at its positions.
  std::vector<STPoseQueries> next_batch(ShuffledOrder& order, Rng& rng) const {
    const World& world = World::get();
    std::vector<STPoseQueries> b;
    for (int i = 0; i < batch_; ++i) {
      const STPoseImage& im = train_[order.next()];
      STPoseQueries q{&im, {}};
      for (const STPoseInstance& inst : im.instances) {
        std::array<double, 4> box = inst.box_px;
        if (o_.boxes == STPoseBoxSource::Jittered) {  // PoET's noisy-box training: move and rescale the box
          const double w = box[2], h = box[3];
          box[2] = w * (1 + rng.uniform(-o_.jitter, o_.jitter));
          box[3] = h * (1 + rng.uniform(-o_.jitter, o_.jitter));
          box[0] += w / 2 - box[2] / 2 + w * rng.uniform(-o_.jitter, o_.jitter);
          box[1] += h / 2 - box[3] / 2 + h * rng.uniform(-o_.jitter, o_.jitter);
        }
        q.boxes.push_back(normalized_box(box, im));
      }
      if (i % world.size() == world.rank()) b.push_back(std::move(q));
    }
    return b;
  }

  // The epochs, selected on the validation split (run_bop_epochs); the selected weights stay in the store.
  void train_epochs() {
    ShuffledOrder order(train_.size(), o_.seed, "stpose.order");
    Rng rng(o_.seed, "stpose.jitter");
    result_.take(run_bop_epochs(
        {.who = "stpose",
         .epochs = model_.epochs,
         .steps_per_epoch = o_.steps_per_epoch > 0 ? o_.steps_per_epoch : std::max(1, int(train_.size()) / batch_),
         .begin_epoch = [&](int) { return double(model_.lr); },
         .train_step = [&](int, int) { return trainer_->run(next_batch(order, rng)); },
         .validate = [&](BopPoseEpochReport& report) { return evaluate(val_queries_, objects_, report, nullptr); }},
        *store_, cb_));
  }

  // The test split, read and scored once with the selected epoch's weights, next to the baselines; the outputs.
  void test() {
    std::vector<BopImageKey> test_keys =
        splits_.test_split ? usable_images(o_.data, o_.test_split, o_.min_visib_fract, "stpose") : splits_.test;
    if (o_.max_test_images > 0 && test_keys.size() > size_t(o_.max_test_images))
      test_keys.resize(size_t(o_.max_test_images));
    std::vector<STPoseImage> test =
        load_images(o_, splits_.test_split ? o_.test_split : o_.train_split, test_keys, int(o_.model.queries));
    std::set<int> test_ids;
    for (const STPoseImage& im : test)
      for (const STPoseInstance& inst : im.instances) test_ids.insert(inst.obj_id);
    const PoseObjects test_objects = load_pose_objects(o_.data, test_ids);
    if (const size_t dropped = annotate(test, test_objects))
      say(fmt::format("stpose: {} test instances show objects the training split does not; they are not scored",
                      dropped));
    if (test.empty()) fail("stpose: no test images in '{}'", o_.data);
    std::vector<STPoseQueries> test_queries = ground_truth_queries(test);
    if (o_.boxes == STPoseBoxSource::Detector) use_detector_boxes(test_queries);
    std::vector<bop::PoseEstimate> baseline_estimates;
    score_baselines(test_queries, test_objects, result_.test, &baseline_estimates);
    result_.test.model_report = evaluate(test_queries, test_objects, result_.test.model, &result_.estimates);
    result_.test.model.epoch = result_.best_epoch;
    if (!o_.out_dir.empty() && World::get().root())
      say(write_bop_pose_outputs(o_.out_dir, "stpose", result_.estimates, baseline_estimates,
                                 result_.test.model_report));
  }

  // The detector's box of each object, the ground truth where it has none.
  void use_detector_boxes(std::vector<STPoseQueries>& queries) const {
    size_t missing = 0;
    for (STPoseQueries& q : queries)
      for (size_t j = 0; j < q.boxes.size(); ++j) {
        auto it = detected_.find({q.image->scene_id, q.image->im_id, q.image->instances[j].obj_id});
        if (it == detected_.end())
          ++missing;
        else
          q.boxes[j] = normalized_box(it->second, *q.image);
      }
    if (missing) say(fmt::format("stpose: {} test instances have no detector box; they use the ground truth", missing));
  }

  const Clock::time_point run_start_ = Clock::now();
  std::shared_ptr<Device> device_;
  const STPoseTrainOptions& o_;
  const BopPoseCallbacks& cb_;
  STPoseConfig model_;  // the options' with the classes and the translation standardization filled in
  const int batch_;
  std::map<std::array<int, 3>, std::array<double, 4>> detected_;
  BopSplits splits_;
  std::vector<STPoseImage> train_, val_;
  std::vector<STPoseQueries> val_queries_;
  PoseObjects objects_;
  std::map<int, int> class_of_;
  MeanPoseBaseline mean_pose_;
  BoxPrior prior_;
  std::shared_ptr<ParameterStore> store_;
  std::unique_ptr<STPosePipeline> trainer_, evaluator_;
  STPoseTrainResult result_;
};

}  // namespace

STPoseTrainResult train_stpose(std::shared_ptr<Device> device, const STPoseTrainOptions& o,
                               const BopPoseCallbacks& cb) {
  return STPoseRun(std::move(device), o, cb).run();
}

}  // namespace vkp
