#include "trainers/bop_pose/common.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numeric>

#include "data/image.h"
#include "runtime/clock.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "trainers/common/schedules.h"
#include "trainers/rmtrack/data.h"

namespace vkp {

namespace {
constexpr float kImageNetMean[3] = {0.485f, 0.456f, 0.406f}, kImageNetStd[3] = {0.229f, 0.224f, 0.225f};
}  // namespace

std::vector<float> resample_planar(const data::ImageU8& rgb, double x0, double y0, double step_x, double step_y,
                                   int width, int height) {
  std::vector<float> out(size_t(3 * width * height));
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const double x = x0 + (u + 0.5) * step_x - 0.5, y = y0 + (v + 0.5) * step_y - 0.5;
      const int xi = int(std::floor(x)), yi = int(std::floor(y));
      const double fx = x - xi, fy = y - yi;
      for (int c = 0; c < 3; ++c) {
        double value = 0;
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) {
            const int px = xi + dx, py = yi + dy;
            if (px < 0 || py < 0 || px >= rgb.width || py >= rgb.height) continue;
            value += (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy) * rgb.at(px, py, c);
          }
        out[size_t((c * height + v) * width + u)] = (float(value / 255.0) - kImageNetMean[c]) / kImageNetStd[c];
      }
    }
  return out;
}

PoseObjects load_pose_objects(const std::string& root, const std::set<int>& ids) {
  const bop::ModelsInfo info = bop::read_models_info(bop::models_info_path(root));
  PoseObjects objects;
  for (int obj_id : ids) {
    auto it = info.find(obj_id);
    if (it == info.end()) fail("bop pose: object {} is not in '{}'", obj_id, bop::models_info_path(root));
    metrics::ObjectModel m;
    m.obj_id = obj_id;
    m.diameter_m = it->second.diameter_m;
    // Every vertex of the PLY as stored, as the BOP toolkit scores ADD(-S) (metrics.h), so held-out numbers are
    // the ones `vkpose eval bop` and the toolkit give.
    m.points_m = bop::read_model_points_m(root, obj_id);
    if (it->second.symmetric()) objects.config.symmetric_obj_ids.insert(obj_id);
    objects.models.push_back(std::move(m));
  }
  return objects;
}

Eigen::Matrix3d chordal_mean(const Eigen::Matrix3d& sum) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  if ((U * svd.matrixV().transpose()).determinant() < 0) U.col(2) *= -1;
  return U * svd.matrixV().transpose();
}

double median_of(std::vector<double> v) { return metrics::error_stats(std::move(v)).median; }

std::vector<double> add_s_in_diameters(const metrics::PoseEvaluator& evaluator, const PoseObjects& objects) {
  std::map<int, double> diameter;
  for (const auto& m : objects.models) diameter[m.obj_id] = m.diameter_m;
  std::vector<double> out;
  for (const metrics::FrameErrors& f : evaluator.frames())
    out.push_back((evaluator.symmetric(f.obj_id) ? f.adds_m : f.add_m) / diameter.at(f.obj_id));
  return out;
}

void MeanPoseBaseline::add(int obj_id, const metrics::Pose& pose) {
  auto [pos, fresh] = sums_.try_emplace(obj_id, Eigen::Matrix3d::Zero(), Eigen::Vector3d::Zero());
  pos->second.first += pose.R, pos->second.second += pose.t_m;
  ++counts_[obj_id];
  all_R_ += pose.R, all_t_ += pose.t_m;
  ++all_;
}

metrics::Pose MeanPoseBaseline::predict(int obj_id) const {
  if (all_ == 0) fail("mean-pose baseline: no training poses");
  auto s = sums_.find(obj_id);
  if (s == sums_.end()) return {chordal_mean(all_R_), all_t_ / double(all_)};
  return {chordal_mean(s->second.first), s->second.second / double(counts_.at(obj_id))};
}

void score_frames(const metrics::PoseEvaluator& evaluator, const PoseObjects& objects, BopPoseEpochReport& report) {
  std::vector<double> rotation, translation;
  for (const metrics::FrameErrors& f : evaluator.frames()) {
    rotation.push_back(f.rotation_deg);
    translation.push_back(f.translation_m);
  }
  const std::vector<double> normalized = add_s_in_diameters(evaluator, objects);
  report.add_accuracy = metrics::accuracy_below(normalized, 0.1);
  report.add_error_median_d = median_of(normalized);
  report.rotation_error_deg_median = median_of(rotation);
  report.translation_error_m_median = median_of(translation);
}

void print_box_prior_comparison(const std::string& model_name, const BopPoseEpochReport& model,
                                const BopPoseEpochReport& box_prior) {
  fmt::print(
      "  box prior (each object's mean rotation and mean box translation code in the instance's own box: the "
      "model's output if it ignored the pixels) {:.1f}%\n"
      "  median errors: {} {:.3f} d ADD(-S), {:.1f} deg / {:.1f} mm; box prior {:.3f} d, {:.1f} deg / {:.1f} mm\n",
      100 * box_prior.add_accuracy, model_name, model.add_error_median_d, model.rotation_error_deg_median,
      1e3 * model.translation_error_m_median, box_prior.add_error_median_d, box_prior.rotation_error_deg_median,
      1e3 * box_prior.translation_error_m_median);
}

void print_validation_and_test(const std::string& model_name, int selected_epoch, const BopPoseSplitScores& validation,
                               const BopPoseSplitScores& test, const std::string& test_source) {
  const BopPoseEpochReport& v = validation.model;
  fmt::print(
      "\nvalidation ({} instances of {} training-split images, never trained on), epoch {} (selected: the least "
      "median ADD(-S) error, {:.3f} d): {} {:.1f}% ADD(-S) < 0.1 d ({:.1f} deg / {:.1f} mm), box prior {:.1f}%, mean "
      "pose {:.1f}%\n",
      validation.instances, validation.images, selected_epoch, v.add_error_median_d, model_name, 100 * v.add_accuracy,
      v.rotation_error_deg_median, 1e3 * v.translation_error_m_median, 100 * validation.box_prior.add_accuracy,
      100 * validation.mean_pose.add_accuracy);
  fmt::print("\ntest ({}; {} instances of {} images), scored once with epoch {}'s weights:\n{}", test_source,
             test.instances, test.images, selected_epoch,
             pose_comparison_table(test.model_report, test.mean_pose_report, model_name));
  fmt::print("test ADD(-S) accuracy at 0.1 d over {} instances: {} {:.1f}%, mean-pose baseline {:.1f}%\n",
             test.instances, model_name, 100 * test.model.add_accuracy, 100 * test.mean_pose.add_accuracy);
  print_box_prior_comparison(model_name, test.model, test.box_prior);
}

void BopPoseTrainResult::take(BopEpochLoopResult&& loop) {
  losses = std::move(loop.losses);
  epochs = std::move(loop.epochs);
  best_epoch = loop.best_epoch;
  validation.model = loop.best;
  validation.model_report = std::move(loop.best_report);
  seconds_per_step = loop.seconds_per_step;
}

std::string validation_baselines_line(const std::string& who, const BopPoseSplitScores& v,
                                      const std::string& box_prior) {
  return fmt::format(
      "{}: validation baselines: mean pose {:.1f}% ADD(-S) < 0.1 d (median {:.3f} d), box prior{} {:.1f}% (median "
      "{:.3f} d)",
      who, 100 * v.mean_pose.add_accuracy, v.mean_pose.add_error_median_d, box_prior, 100 * v.box_prior.add_accuracy,
      v.box_prior.add_error_median_d);
}

void print_bop_pose_run(const std::string& model_name, const BopPoseTrainResult& r, const std::string& test_split) {
  print_validation_and_test(model_name, r.best_epoch, r.validation, r.test,
                            r.test_split ? "split " + test_split : "training-split images carved out");
  fmt::print("{} training steps, {:.3f} s per step; loss first {:.4f}, last {:.4f}; {:.1f} s in all\n", r.losses.size(),
             r.seconds_per_step, r.losses.front(), r.losses.back(), r.seconds);
}

std::map<std::string, double> bop_pose_metrics(const BopPoseTrainResult& r) {
  std::map<std::string, double> m;
  for (const auto& [prefix, s] :
       {std::pair{std::string("val_"), &r.validation}, std::pair{std::string("test_"), &r.test}}) {
    m[prefix + "add_accuracy"] = s->model.add_accuracy;
    m[prefix + "add_error_median_d"] = s->model.add_error_median_d;
    m[prefix + "mean_pose_add_accuracy"] = s->mean_pose.add_accuracy;
    m[prefix + "box_prior_add_accuracy"] = s->box_prior.add_accuracy;
    m[prefix + "box_prior_add_error_median_d"] = s->box_prior.add_error_median_d;
  }
  m["best_epoch"] = double(r.best_epoch);
  m["final_loss"] = r.losses.empty() ? NAN : double(r.losses.back());
  return m;
}

Eigen::Vector3d box_translation_code(const Eigen::Vector3d& t, const Eigen::Matrix3d& K, const Eigen::Vector2d& c,
                                     double s, double diameter_m) {
  const Eigen::Vector2d o(K(0, 0) * t.x() / t.z() + K(0, 2), K(1, 1) * t.y() / t.z() + K(1, 2));
  const Eigen::Vector2d d = (o - c) / s;
  return {d.x(), d.y(), t.z() * s / (K(0, 0) * diameter_m)};
}

Eigen::Vector3d translation_from_box_code(const Eigen::Vector3d& code, const Eigen::Matrix3d& K,
                                          const Eigen::Vector2d& c, double s, double diameter_m) {
  const double tz = std::max(code.z() * K(0, 0) * diameter_m / s, 1e-3);
  const Eigen::Vector2d o = c + code.head<2>() * s;
  return {(o.x() - K(0, 2)) * tz / K(0, 0), (o.y() - K(1, 2)) * tz / K(1, 1), tz};
}

Eigen::Matrix3d ray_rotation(const Eigen::Matrix3d& K, const Eigen::Vector2d& pixel) {
  const Eigen::Vector3d ray = K.inverse() * Eigen::Vector3d(pixel.x(), pixel.y(), 1.0);
  return Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), ray).toRotationMatrix();
}

void BoxPrior::add(int obj_id, const metrics::Pose& pose, const Eigen::Vector3d& code) {
  rotation_.add(obj_id, pose);
  auto [pos, fresh] = codes_.try_emplace(obj_id, Eigen::Vector3d::Zero(), 0);
  pos->second.first += code;
  ++pos->second.second;
  all_codes_ += code;
  ++all_;
}

metrics::Pose BoxPrior::predict(int obj_id, const Eigen::Matrix3d& K, const Eigen::Vector2d& c, double s,
                                double diameter_m) const {
  if (all_ == 0) fail("box prior: no training poses");
  auto found = codes_.find(obj_id);
  const Eigen::Vector3d code = found == codes_.end() ? Eigen::Vector3d(all_codes_ / double(all_))
                                                     : Eigen::Vector3d(found->second.first / found->second.second);
  return {rotation_.predict(obj_id).R, translation_from_box_code(code, K, c, s, diameter_m)};
}

BopPoseCallbacks printing_callbacks() {
  BopPoseCallbacks cb;
  cb.message = [](const std::string& m) {
    fmt::print("{}\n", m);
    std::fflush(stdout);
  };
  auto last_print = std::make_shared<std::chrono::steady_clock::time_point>(std::chrono::steady_clock::now());
  cb.progress = [last_print](int epoch, int step, int steps, float loss, double rate) {
    auto now = std::chrono::steady_clock::now();
    if (step != steps && std::chrono::duration<double>(now - *last_print).count() < 5.0) return;
    *last_print = now;
    fmt::print("epoch {} step {:>5}/{}  loss {:.4f}  {:.2f} steps/s\n", epoch, step, steps, loss, rate);
    std::fflush(stdout);
  };
  cb.epoch = [](const BopPoseEpochReport& r) {
    fmt::print(
        "epoch {}: mean loss {:.4f}, lr {:g}; validation ADD(-S) < 0.1 d {:.1f}%, median ADD(-S) {:.3f} d, "
        "median rotation error {:.1f} deg, median translation error {:.1f} mm ({:.1f} s)\n",
        r.epoch, r.train_loss, r.lr, 100 * r.add_accuracy, r.add_error_median_d, r.rotation_error_deg_median,
        1e3 * r.translation_error_m_median, r.seconds);
    std::fflush(stdout);
  };
  return cb;
}

std::optional<std::array<int, 4>> usable_box(const bop::GtInfo& info, double min_visib_fract) {
  if (info.visib_fract < min_visib_fract) return std::nullopt;
  const std::array<int, 4> box = info.bbox_obj[2] > 0 ? info.bbox_obj : info.bbox_visib;
  if (box[2] <= 0 || box[3] <= 0) return std::nullopt;
  return box;
}

std::vector<BopImageKey> usable_images(const std::string& root, const std::string& split, double min_visib_fract,
                                       const std::string& who) {
  std::vector<BopImageKey> keys;
  for (int scene_id : list_scenes(root, split)) {
    const std::string dir = bop::scene_dir(root, split, scene_id);
    const bop::Scene scene = bop::read_scene(dir);
    if (scene.gt_info.empty()) fail("{}: scene '{}' has no scene_gt_info.json (the trainer needs its boxes)", who, dir);
    for (const auto& [im_id, instances] : scene.gt) {
      const auto& infos = scene.gt_info.at(im_id);  // read_scene checked: one per instance
      if (std::any_of(infos.begin(), infos.end(), [&](const bop::GtInfo& i) { return usable_box(i, min_visib_fract); }))
        keys.push_back({scene_id, im_id});
    }
  }
  return keys;
}

namespace {

// Splits `keys` into those `held` marks and the rest, in order.
void separate(const std::vector<BopImageKey>& keys, const std::vector<bool>& held, std::vector<BopImageKey>& kept,
              std::vector<BopImageKey>& out) {
  kept.clear();
  for (size_t i = 0; i < keys.size(); ++i) (held[i] ? out : kept).push_back(keys[i]);
}

std::vector<bool> carve_images(const std::vector<BopImageKey>& keys, const ValidationCarve& carve) {
  std::vector<SequenceFrame> frames;
  for (const BopImageKey& k : keys) frames.push_back({k.scene_id, k.im_id});
  return carve_validation_chunks(frames, carve);
}

}  // namespace

void for_each_image(const std::string& root, const std::string& split, const std::vector<BopImageKey>& keys,
                    const std::function<void(const bop::Scene&, const BopImageKey&)>& visit) {
  bop::Scene scene;
  int scene_id = -1;
  for (const BopImageKey& key : keys) {
    if (key.scene_id != scene_id) {
      scene = bop::read_scene(bop::scene_dir(root, split, key.scene_id));
      scene_id = key.scene_id;
    }
    visit(scene, key);
  }
}

BopSplits split_bop_images(const std::string& root, const std::string& train_split, const std::string& test_split,
                           double min_visib_fract, const BopValidation& validation, const std::string& who) {
  BopSplits s;
  std::vector<BopImageKey> all = usable_images(root, train_split, min_visib_fract, who);
  if (all.empty()) fail("{}: no usable images in '{}/{}'", who, root, train_split);
  s.test_split = test_split != train_split && std::filesystem::is_directory(std::filesystem::path(root) / test_split);
  if (!s.test_split) {  // 20% of the training images, as every 5th was before the validation split came
    std::vector<BopImageKey> rest;
    separate(all, carve_images(all, {.fraction = 0.2, .chunk = validation.carve.chunk}), rest, s.test);
    all = std::move(rest);
  }
  std::vector<bool> held(all.size(), false);
  if (!validation.scenes.empty()) {
    const std::set<int> scenes(validation.scenes.begin(), validation.scenes.end());
    std::set<int> present;
    for (size_t i = 0; i < all.size(); ++i) {
      held[i] = scenes.count(all[i].scene_id) > 0;
      if (held[i]) present.insert(all[i].scene_id);
    }
    for (int scene : scenes)
      if (!present.count(scene))
        fail("{}: validation scene {} has no usable images in '{}/{}'", who, scene, root, train_split);
  } else {
    held = carve_images(all, validation.carve);
  }
  separate(all, held, s.train, s.val);
  if (s.train.empty()) fail("{}: the validation scenes take every training image of '{}/{}'", who, root, train_split);
  return s;
}

ShuffledOrder::ShuffledOrder(size_t n, uint64_t seed, const std::string& stream)
    : rng_(seed, stream), order_(n), cursor_(n) {
  std::iota(order_.begin(), order_.end(), size_t(0));
}

size_t ShuffledOrder::next() {
  if (cursor_ == order_.size()) {
    for (size_t j = order_.size(); j-- > 1;) std::swap(order_[j], order_[rng_.below(j + 1)]);
    cursor_ = 0;
  }
  return order_[cursor_++];
}

bop::PoseEstimate pose_estimate(int scene_id, int im_id, int obj_id, const metrics::Pose& pose) {
  bop::PoseEstimate e;
  e.scene_id = scene_id, e.im_id = im_id, e.obj_id = obj_id;
  e.R = pose.R, e.t_m = pose.t_m;
  return e;
}

Eigen::Matrix3d rotation_from_6d(const float* r6) {
  Eigen::Vector3d a1(r6[0], r6[1], r6[2]), a2(r6[3], r6[4], r6[5]);
  Eigen::Vector3d x = a1.norm() > 1e-12 ? Eigen::Vector3d(a1.normalized()) : Eigen::Vector3d::UnitX();
  Eigen::Vector3d z = x.cross(a2);
  z = z.norm() > 1e-12 ? Eigen::Vector3d(z.normalized()) : Eigen::Vector3d(x.unitOrthogonal());
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return R;
}

std::string pose_comparison_table(const metrics::PoseReport& model, const metrics::PoseReport& baseline,
                                  const std::string& model_name) {
  std::vector<std::pair<const metrics::ObjectReport*, const metrics::ObjectReport*>> rows;
  for (size_t i = 0; i < model.objects.size(); ++i) {
    const metrics::ObjectReport* b = nullptr;
    for (const auto& o : baseline.objects)
      if (o.obj_id == model.objects[i].obj_id) b = &o;
    rows.push_back({&model.objects[i], b});
  }
  rows.push_back({&model.mean, &baseline.mean});
  rows.push_back({&model.all, &baseline.all});
  const std::string base = "mean pose";
  const size_t w = std::max<size_t>({model_name.size(), base.size(), 7});
  auto pct = [](const metrics::ObjectReport* r, double metrics::ObjectReport::*field) {
    return !r || std::isnan(r->*field) ? std::string("-") : fmt::format("{:.1f}", 100 * (r->*field));
  };
  std::string out = fmt::format("{:<14} {:>6} |{:^{}}|{:^{}}|{:^{}}|\n", "", "", "ADD < 0.1d (table 1)", 2 * w + 3,
                                "ADD-S < 0.1d (table 2)", 2 * w + 3, "ADD(-S) < 0.1d", 2 * w + 3);
  out += fmt::format("{:<14} {:>6} |", "object", "frames");
  for (int k = 0; k < 3; ++k) out += fmt::format(" {:>{}} {:>{}} |", model_name, w, base, w);
  out += "\n";
  for (const auto& [m, b] : rows) {
    out += fmt::format("{:<14} {:>6} |", m->name + (m->symmetric ? " (s)" : ""), m->frames);
    for (auto field : {&metrics::ObjectReport::add_accuracy, &metrics::ObjectReport::adds_accuracy,
                       &metrics::ObjectReport::add_s_accuracy})
      out += fmt::format(" {:>{}} {:>{}} |", pct(m, field), w, pct(b, field), w);
    out += "\n";
  }
  out += "rates in %; (s): symmetric, ADD-S in ADD(-S); mean = mean of the object rows, all = every crop\n";
  return out;
}

BopEpochLoopResult run_bop_epochs(const BopEpochLoop& loop, ParameterStore& store, const BopPoseCallbacks& cb) {
  BopEpochLoopResult result;
  EarlyStopping stopping(loop.patience >= 0 ? loop.patience : loop.epochs, 0.0, MetricMode::Min);
  std::vector<float> best_weights;
  double train_seconds = 0;
  int steps_done = 0;
  for (int epoch = 0; epoch < loop.epochs; ++epoch) {
    const auto epoch_start = std::chrono::steady_clock::now();
    BopPoseEpochReport report;
    report.epoch = epoch + 1;
    report.lr = loop.begin_epoch(epoch);
    double loss_sum = 0;
    for (int s = 0; s < loop.steps_per_epoch; ++s) {
      float loss = loop.train_step(epoch, s);
      if (World::get().distributed())  // data-parallel: the mean of the ranks' losses, the global batch's
        loss = float(World::get().average(loss, fmt::format("the loss of epoch {} step {}", epoch + 1, s + 1)));
      if (!std::isfinite(loss)) fail("{}: loss became {} at epoch {} step {}", loop.who, loss, epoch + 1, s + 1);
      result.losses.push_back(loss);
      loss_sum += loss;
      ++steps_done;
      if (cb.progress) cb.progress(epoch + 1, s + 1, loop.steps_per_epoch, loss, (s + 1) / seconds_since(epoch_start));
    }
    train_seconds += seconds_since(epoch_start);
    report.train_loss = loss_sum / loop.steps_per_epoch;
    metrics::PoseReport per_object = loop.validate(report);
    report.seconds = seconds_since(epoch_start);
    result.epochs.push_back(report);
    if (cb.epoch) cb.epoch(report);
    stopping.update(report.add_error_median_d);  // the median: continuous, it moves before the accuracy at 0.1 d
    if (stopping.improved()) {
      result.best_epoch = epoch + 1;
      result.best = report;
      result.best_report = std::move(per_object);
      best_weights = store.snapshot();
      if (loop.on_best) loop.on_best(epoch, steps_done);
    }
    if (loop.patience >= 0 && stopping.should_stop()) {
      if (cb.message)
        cb.message(fmt::format("{}: early stop after epoch {} (best {})", loop.who, epoch + 1, result.best_epoch));
      break;
    }
  }
  result.seconds_per_step = steps_done ? train_seconds / steps_done : 0;
  if (best_weights.empty()) fail("{}: no epoch had a finite median validation ADD(-S) error", loop.who);
  store.restore(best_weights);
  return result;
}

std::string write_bop_pose_outputs(const std::string& out_dir, const std::string& model_name,
                                   const std::vector<bop::PoseEstimate>& model_estimates,
                                   const std::vector<bop::PoseEstimate>& mean_pose_estimates,
                                   const metrics::PoseReport& model_report) {
  const std::filesystem::path dir(out_dir);
  const std::string results = model_name + "_results.csv";
  bop::write_results_csv((dir / results).string(), model_estimates);
  bop::write_results_csv((dir / "mean_pose_results.csv").string(), mean_pose_estimates);
  model_report.write_json((dir / "report.json").string());
  return fmt::format("{}: wrote {}, mean_pose_results.csv and report.json (the test) to {}", model_name, results,
                     out_dir);
}

}  // namespace vkp
