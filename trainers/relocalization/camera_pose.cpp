#include "trainers/relocalization/camera_pose.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "data/metrics.h"
#include "layers/ops/dropout.h"
#include "layers/ops/eltwise.h"
#include "layers/ops/loss.h"
#include "layers/ops/matmul.h"
#include "runtime/clock.h"
#include "runtime/device.h"
#include "runtime/distributed.h"
#include "runtime/error.h"
#include "runtime/graph.h"
#include "runtime/random.h"
#include "runtime/step.h"
#include "trainers/common/sharded_eval.h"
#include "trainers/io/checkpoint.h"
#include "trainers/io/safetensors.h"

namespace vkp {

namespace {

using Clock = std::chrono::steady_clock;

double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t m = v.size() / 2;
  return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

double mean(const std::vector<double>& v) {
  return v.empty() ? std::nan("") : std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
}

// (w, x, y, z), normalized, on the hemisphere of `reference` (<q, reference> >= 0). q and -q are one rotation; a
// fixed w >= 0 cut would split camera orientations whose w is near 0 (a camera looking along the horizon of a z-up
// scene) into far-apart targets, and the regressor would average them.
std::array<float, 4> quaternion_target(const Eigen::Quaterniond& q, const Eigen::Quaterniond& reference) {
  Eigen::Quaterniond u = q.normalized();
  const double s = u.coeffs().dot(reference.coeffs()) < 0 ? -1.0 : 1.0;
  return {float(s * u.w()), float(s * u.x()), float(s * u.y()), float(s * u.z())};
}

// The regressors' (and the VGG19 fine-tuning's) targets: translation standardized per axis (metres are
// scene-dependent), the quaternion as is, on the hemisphere of the training set's mean rotation.
struct PoseTargets {
  Eigen::Vector3d translation_mean = Eigen::Vector3d::Zero(), translation_std = Eigen::Vector3d::Ones();
  Eigen::Quaterniond reference = Eigen::Quaterniond::Identity();  // the hemisphere's
  std::vector<float> rotation;                                    // [n, 4]
  std::vector<float> translation;                                 // [n, 3]
};

// The targets of `labels`, standardized by their own statistics, or by `fitted`'s (the training set's) when given.
PoseTargets pose_targets(const std::vector<CameraPoseLabel>& labels, const PoseTargets* fitted = nullptr) {
  const size_t n = labels.size();
  PoseTargets t;
  if (fitted) {
    t.translation_mean = fitted->translation_mean, t.translation_std = fitted->translation_std;
    t.reference = fitted->reference;
  } else {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
    for (const auto& l : labels) sum += l.position_m;
    t.translation_mean = sum / double(n);
    for (const auto& l : labels) sq += (l.position_m - t.translation_mean).cwiseAbs2();
    t.translation_std = (sq / double(n)).cwiseSqrt();
    for (int a = 0; a < 3; ++a)
      if (t.translation_std[a] < 1e-9) t.translation_std[a] = 1.0;
    t.reference = mean_pose(labels).q;
  }
  t.rotation.resize(n * 4);
  t.translation.resize(n * 3);
  for (size_t i = 0; i < n; ++i) {
    auto q = quaternion_target(labels[i].q, t.reference);
    std::copy(q.begin(), q.end(), t.rotation.begin() + std::ptrdiff_t(i * 4));
    Eigen::Vector3d v = (labels[i].position_m - t.translation_mean).cwiseQuotient(t.translation_std);
    for (int a = 0; a < 3; ++a) t.translation[i * 3 + size_t(a)] = float(v[a]);
  }
  return t;
}

// An image file resized to size x size, 8-bit BGR as decoded.
cv::Mat read_resized(const std::string& path, int size) {
  cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (bgr.empty()) fail("camera-pose: cannot read image '{}'", path);
  cv::Mat resized;
  cv::resize(bgr, resized, cv::Size(size, size), 0, 0, cv::INTER_AREA);
  return resized;
}

// [3, size, size] RGB, ImageNet mean / std normalized, into `chw`.
void normalize_into(const cv::Mat& bgr, float* chw) {
  const float mean_rgb[3] = {0.485f, 0.456f, 0.406f}, std_rgb[3] = {0.229f, 0.224f, 0.225f};  // ImageNet
  const size_t h = size_t(bgr.rows), w = size_t(bgr.cols);
  for (size_t y = 0; y < h; ++y)
    for (size_t x = 0; x < w; ++x) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(int(y), int(x));
      for (size_t c = 0; c < 3; ++c) chw[(c * h + y) * w + x] = (float(p[2 - c]) / 255.0f - mean_rgb[c]) / std_rgb[c];
    }
}

// torchvision vgg19 weights into VGG19's parameters; the fine-tuning head is not in such a file.
void load_vgg19_weights(ParameterStore& store, const std::string& path) {
  if (path.empty()) return;
  LoadReport report = load_parameters(store, SafeTensorsFile::read(path), {.strict = false});
  std::erase_if(report.missing, [](const std::string& name) { return name.starts_with("pose_head."); });
  if (!report.missing.empty() || !report.mismatched.empty())
    fail("camera-pose: VGG19 weights '{}' do not match the model: {}", path, report.problems());
}

}  // namespace

std::vector<float> load_vgg_image(const std::string& path, int size) {
  std::vector<float> chw(size_t(3) * size_t(size) * size_t(size));
  normalize_into(read_resized(path, size), chw.data());
  return chw;
}

std::shared_ptr<ParameterStore> prepare_vgg19(const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& c,
                                              const std::vector<std::string>& train_image_paths,
                                              const std::vector<CameraPoseLabel>& train_labels,
                                              const std::string& vgg_weights,
                                              const std::function<void(const VggFinetuneEpoch&)>& progress) {
  const auto& f = c.vgg_finetune;
  const int64_t size = c.image_size;
  Vgg19Config vc = c.vgg;
  vc.stop_after = Vgg19Stage::Fc7;
  auto store = std::make_shared<ParameterStore>(c.seed);
  if (f.epochs <= 0) {
    Graph g(device, Graph::Mode::Capture, store);  // declares VGG19's parameters; never compiled
    g.training = false;
    build_vgg19(g, g.input("image", {1, 3, size, size}), vc);
    store->materialize(*device);
    load_vgg19_weights(*store, vgg_weights);
    return store;
  }
  const int64_t n = int64_t(train_labels.size());
  if (n == 0 || train_image_paths.size() != train_labels.size())
    fail("camera-pose: VGG19 fine-tuning needs one pose per training image ({} images, {} poses)",
         train_image_paths.size(), train_labels.size());
  if (f.batch <= 0 || f.lr <= 0)
    fail("camera-pose: VGG19 fine-tuning batch {} and lr {} must be positive", f.batch, f.lr);
  const int64_t batch = std::min<int64_t>(f.batch, n);  // drop_last
  const PoseTargets targets = pose_targets(train_labels);
  // Data-parallel: each rank trains on the images at its positions of every global batch.
  const World& world = World::get();
  if (batch % world.size() != 0)
    fail("camera-pose: VGG19 fine-tuning batch {} (the global batch) does not divide among {} ranks", batch,
         world.size());
  const int64_t rank_batch = batch / world.size();

  Graph g(device, Graph::Mode::Capture, store);
  g.seed = c.seed;
  Tensor image = g.input("image", {rank_batch, 3, size, size});
  Tensor target = g.input("pose_target", {rank_batch, 7});
  Tensor fc7 = build_vgg19(g, image, vc).fc7;
  Tensor head_w = g.parameter("pose_head.weight", {7, fc7.dim(1)}, Init::normal(0.0, 0.01));
  Tensor head_b = g.parameter("pose_head.bias", {7}, Init::zeros());
  Tensor loss = mse_loss(linear(dropout(fc7, vc.dropout), head_w, head_b), target);
  g.retain(loss);
  g.backward(loss);
  Optimizer optimizer(g, {.kind = OptimizerKind::Adam, .lr = f.lr});
  CompiledStep step = g.compile();
  load_vgg19_weights(*store, vgg_weights);

  std::vector<cv::Mat> images;  // decoded once, 8-bit: the epochs reread them from memory
  images.reserve(size_t(n));
  for (const auto& path : train_image_paths) images.push_back(read_resized(path, int(size)));
  const size_t pixels = size_t(3 * size * size);
  std::vector<float> input(size_t(rank_batch) * pixels), y(size_t(rank_batch * 7));
  Rng rng(c.seed, "camera_pose.vgg_finetune");
  std::vector<int64_t> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  const int64_t steps = n / batch;
  auto start = Clock::now();
  for (int epoch = 1; epoch <= f.epochs; ++epoch) {
    for (size_t i = order.size(); i-- > 1;) std::swap(order[i], order[rng.below(i + 1)]);
    double sum = 0;
    for (int64_t s = 0; s < steps; ++s) {
      for (int64_t slot = 0; slot < rank_batch; ++slot) {
        const size_t i = size_t(order[size_t(s * batch + slot * world.size() + world.rank())]);
        normalize_into(images[i], input.data() + size_t(slot) * pixels);
        std::copy_n(targets.translation.begin() + std::ptrdiff_t(i * 3), 3, y.begin() + slot * 7);
        std::copy_n(targets.rotation.begin() + std::ptrdiff_t(i * 4), 4, y.begin() + slot * 7 + 3);
      }
      step.upload(image, input);
      step.upload(target, y);
      step.run();
      float value = step.read_scalar(loss);
      if (!std::isfinite(value)) fail("camera-pose: VGG19 fine-tuning loss became {} in epoch {}", value, epoch);
      if (world.distributed()) value = float(World::get().average(value, "the VGG19 fine-tuning loss"));
      sum += value;
    }
    if (progress) progress({epoch, sum / double(steps), seconds_since(start)});
  }
  return store;
}

std::vector<float> extract_vgg19_fc7(const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& c,
                                     const std::shared_ptr<ParameterStore>& vgg,
                                     const std::vector<std::string>& image_paths,
                                     const std::function<void(size_t, size_t)>& progress) {
  if (image_paths.empty()) fail("camera-pose: no images to extract VGG19 features from");
  if (c.feature_batch <= 0) fail("camera-pose: feature_batch {} must be positive", c.feature_batch);
  const int64_t batch = c.feature_batch, size = c.image_size;
  Graph g(device, Graph::Mode::Capture, vgg);
  g.training = false;
  Tensor image = g.input("image", {batch, 3, size, size});
  Vgg19Config vc = c.vgg;
  vc.stop_after = Vgg19Stage::Fc7;
  Tensor fc7 = build_vgg19(g, image, vc).fc7;
  g.retain(fc7);
  CompiledStep step = g.compile();
  const int64_t width = fc7.shape()[1];
  const size_t pixels = size_t(3 * size * size);
  std::vector<float> features;
  features.reserve(image_paths.size() * size_t(width));
  std::vector<float> input(size_t(batch) * pixels);
  // Data-parallel: each rank extracts every ranks-th batch; every rank gets all the features.
  const size_t batches = (image_paths.size() + size_t(batch) - 1) / size_t(batch);
  const std::vector<std::vector<float>> per_batch = sharded_batches(batches, "VGG19 features", [&](size_t b) {
    const size_t first = b * size_t(batch), count = std::min(size_t(batch), image_paths.size() - first);
    std::fill(input.begin(), input.end(), 0.0f);  // a short last batch is padded with zeros
    for (size_t i = 0; i < count; ++i) {
      normalize_into(read_resized(image_paths[first + i], int(size)), input.data() + i * pixels);
    }
    step.upload(image, input);
    step.run();
    std::vector<float> out = step.read(fc7);
    out.resize(count * size_t(width));
    if (progress) progress(first + count, image_paths.size());
    return out;
  });
  for (const std::vector<float>& out : per_batch) features.insert(features.end(), out.begin(), out.end());
  return features;
}

CameraPoseTrainResult train_camera_pose(const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& c,
                                        const std::vector<float>& train_features, int64_t dim,
                                        const std::vector<CameraPoseLabel>& train_labels,
                                        const std::vector<float>& predict_features, const std::string& model_path,
                                        const std::function<void(const CameraPoseEpoch&)>& progress,
                                        const ParameterStore* feature_extractor) {
  return train_camera_pose(
      device, c, train_features, dim, train_labels, {}, [&] { return predict_features; }, model_path, progress,
      feature_extractor);
}

namespace {

void check_camera_pose_inputs(const CameraPoseCnnConfig& c, const std::vector<float>& train_features, int64_t dim,
                              const std::vector<CameraPoseLabel>& train_labels,
                              const CameraPoseValidation& validation) {
  const int64_t n = int64_t(train_labels.size());
  if (n == 0) fail("camera-pose: no training samples");
  if (dim <= 0 || int64_t(train_features.size()) != n * dim)
    fail("camera-pose: {} feature values for {} samples of {} dimensions", train_features.size(), n, dim);
  const int64_t val_rows = int64_t(validation.labels.size());
  if (int64_t(validation.features.size()) != val_rows * dim)
    fail("camera-pose: {} validation feature values for {} samples of {} dimensions", validation.features.size(),
         val_rows, dim);
  if (c.batch <= 0 || c.epochs < 0) fail("camera-pose: batch {} and epochs {} must be positive", c.batch, c.epochs);
}

// Poses from the raw outputs: the quaternion normalized, the translation un-standardized.
std::vector<CameraPoseLabel> poses_of(const std::vector<float>& rot, const std::vector<float>& trans,
                                      const CameraPoseTrainResult& result) {
  std::vector<CameraPoseLabel> out;
  for (size_t b = 0; b < rot.size() / 4; ++b) {
    CameraPoseLabel p;
    Eigen::Quaterniond q(rot[b * 4], rot[b * 4 + 1], rot[b * 4 + 2], rot[b * 4 + 3]);
    p.q = q.norm() > 0 ? q.normalized() : Eigen::Quaterniond::Identity();
    for (int a = 0; a < 3; ++a)
      p.position_m[a] = result.translation_mean[a] + result.translation_std[a] * double(trans[b * 3 + size_t(a)]);
    out.push_back(p);
  }
  return out;
}

double mse(const std::vector<float>& a, const std::vector<float>& b) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) sum += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
  return a.empty() ? std::nan("") : sum / double(a.size());
}

// The model file: the LSA basis, the translation standardization, both regressors and, when given, the fine-tuned
// VGG19 (its pose head left out), with the config in the metadata.
void write_camera_pose_model(const std::string& model_path, const CameraPoseCnnConfig& c, int64_t dim,
                             const CameraPoseTrainResult& result, const ParameterStore& store,
                             const ParameterStore* feature_extractor) {
  const int64_t k = result.lsa.components;
  SafeTensorsFile file;
  file.tensors["lsa.basis"] = SafeTensor::from_f32({k, dim}, result.lsa.basis);
  file.tensors["lsa.scale"] = SafeTensor::from_f32({1}, {result.lsa.scale});
  file.tensors["lsa.singular_values"] = SafeTensor::from_f32(
      {k}, std::vector<float>(result.lsa.singular_values.begin(), result.lsa.singular_values.end()));
  std::vector<float> mean_std;
  for (int a = 0; a < 3; ++a) mean_std.push_back(float(result.translation_mean[a]));
  for (int a = 0; a < 3; ++a) mean_std.push_back(float(result.translation_std[a]));
  file.tensors["target.translation_mean_std"] = SafeTensor::from_f32({2, 3}, mean_std);
  for (size_t i = 0; i < store.entries().size(); ++i)
    file.tensors[store.entry(int(i)).name] = SafeTensor::from_f32(store.entry(int(i)).shape, store.read_values(int(i)));
  if (feature_extractor)
    for (size_t i = 0; i < feature_extractor->entries().size(); ++i) {
      const ParameterStore::Entry& e = feature_extractor->entry(int(i));
      if (!e.name.starts_with("pose_head."))
        file.tensors["vgg19." + e.name] = SafeTensor::from_f32(e.shape, feature_extractor->read_values(int(i)));
    }
  file.metadata["config"] = camera_pose_cnn_config_json(c);
  file.write(model_path);  // temp file + rename
}

}  // namespace

CameraPoseTrainResult train_camera_pose(
    const std::shared_ptr<Device>& device, const CameraPoseCnnConfig& c, const std::vector<float>& train_features,
    int64_t dim, const std::vector<CameraPoseLabel>& train_labels, const CameraPoseValidation& validation,
    const std::function<std::vector<float>()>& test_features, const std::string& model_path,
    const std::function<void(const CameraPoseEpoch&)>& progress, const ParameterStore* feature_extractor) {
  check_camera_pose_inputs(c, train_features, dim, train_labels, validation);
  const int64_t n = int64_t(train_labels.size());
  const int64_t val_rows = int64_t(validation.labels.size());
  CameraPoseTrainResult result;
  auto lsa_start = Clock::now();
  result.lsa = fit_lsa(train_features, n, dim, c.lsa);
  result.lsa_seconds = seconds_since(lsa_start);
  const int64_t k = result.lsa.components;
  std::vector<float> z = result.lsa.transform(train_features, n);
  const std::vector<float> val_z =
      val_rows ? result.lsa.transform(validation.features, val_rows) : std::vector<float>{};

  PoseTargets targets = pose_targets(train_labels);
  const PoseTargets val_targets = pose_targets(validation.labels, &targets);
  result.translation_mean = targets.translation_mean;
  result.translation_std = targets.translation_std;
  const std::vector<float>& rot_targets = targets.rotation;
  const std::vector<float>& trans_targets = targets.translation;

  const int64_t batch = std::min<int64_t>(c.batch, n);  // drop_last; fewer samples than a batch: one step
  result.batch = int(batch);
  result.steps_per_epoch = int(n / batch);
  auto store = std::make_shared<ParameterStore>(c.seed);
  PoseCnnConfig rot_config = c.rotation, trans_config = c.translation;
  rot_config.outputs = 4;
  trans_config.outputs = 3;

  // Data-parallel: each rank trains on the samples at its positions of every global batch; every rank evaluates all.
  World& world = World::get();
  if (batch % world.size() != 0)
    fail("camera-pose: batch {} (the global batch) does not divide among {} ranks", batch, world.size());
  const int64_t rank_batch = batch / world.size();
  Graph g(device, Graph::Mode::Capture, store);
  g.seed = c.seed;
  Tensor x = g.input("lsa", {rank_batch, k});
  Tensor rot_target = g.input("rotation_target", {rank_batch, 4});
  Tensor trans_target = g.input("translation_target", {rank_batch, 3});
  // Two independent models: disjoint parameters, so one step on the summed loss trains each on its own MSE.
  Tensor rot_loss = mse_loss(build_pose_cnn(g, x, rot_config), rot_target);
  Tensor trans_loss = mse_loss(build_pose_cnn(g, x, trans_config), trans_target);
  g.retain(rot_loss);
  g.retain(trans_loss);
  g.backward(add(rot_loss, trans_loss));
  Optimizer optimizer(g, {.kind = c.optimizer, .lr = c.lr});
  CompiledStep step = g.compile();

  Graph eval(device, Graph::Mode::Capture, store);
  eval.training = false;
  Tensor eval_x = eval.input("lsa", {batch, k});
  Tensor rot_out = build_pose_cnn(eval, eval_x, rot_config);
  Tensor trans_out = build_pose_cnn(eval, eval_x, trans_config);
  eval.retain(rot_out);
  eval.retain(trans_out);
  CompiledStep eval_step = eval.compile();

  std::vector<float> bx(size_t(batch * k)), br(size_t(rank_batch * 4)), bt(size_t(rank_batch * 3));
  std::vector<float> rank_x(size_t(rank_batch * k));
  // The raw outputs (quaternion, standardized translation) for the `rows` rows of LSA features `pz`.
  // Data-parallel: each rank runs every ranks-th batch; every rank gets all the outputs.
  auto run_eval = [&](const std::vector<float>& pz, int64_t rows, std::vector<float>& rot, std::vector<float>& trans) {
    rot.clear();
    trans.clear();
    const std::vector<std::vector<float>> per_batch =
        sharded_batches(size_t((rows + batch - 1) / batch), "camera-pose outputs", [&](size_t b) {
          const int64_t first = int64_t(b) * batch, count = std::min(batch, rows - first);
          std::fill(bx.begin(), bx.end(), 0.0f);
          std::copy_n(pz.begin() + first * k, count * k, bx.begin());
          eval_step.upload(eval_x, bx);
          eval_step.run();
          const std::vector<float> r = eval_step.read(rot_out), t = eval_step.read(trans_out);
          std::vector<float> out(r.begin(), r.begin() + count * 4);  // the rotations, then the translations
          out.insert(out.end(), t.begin(), t.begin() + count * 3);
          return out;
        });
    for (const std::vector<float>& out : per_batch) {
      const size_t count = out.size() / 7;
      rot.insert(rot.end(), out.begin(), out.begin() + std::ptrdiff_t(count * 4));
      trans.insert(trans.end(), out.begin() + std::ptrdiff_t(count * 4), out.end());
    }
  };

  Rng rng(c.seed, "camera_pose.order");
  std::vector<int64_t> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::vector<float> val_rot, val_trans;
  auto start = Clock::now();
  for (int epoch = 1; epoch <= c.epochs; ++epoch) {
    for (size_t i = order.size(); i-- > 1;) std::swap(order[i], order[rng.below(i + 1)]);
    double rot_sum = 0, trans_sum = 0;
    for (int s = 0; s < result.steps_per_epoch; ++s) {
      for (int64_t slot = 0; slot < rank_batch; ++slot) {
        const int64_t i = order[size_t(s * batch + slot * world.size() + world.rank())];
        std::copy_n(z.begin() + i * k, k, rank_x.begin() + slot * k);
        std::copy_n(rot_targets.begin() + i * 4, 4, br.begin() + slot * 4);
        std::copy_n(trans_targets.begin() + i * 3, 3, bt.begin() + slot * 3);
      }
      step.upload(x, rank_x);
      step.upload(rot_target, br);
      step.upload(trans_target, bt);
      step.run();
      double lr_value = step.read_scalar(rot_loss), lt_value = step.read_scalar(trans_loss);
      if (!std::isfinite(lr_value) || !std::isfinite(lt_value))
        fail("camera-pose: loss became {} (rotation) / {} (translation) in epoch {}", lr_value, lt_value, epoch);
      if (world.distributed()) {
        lr_value = world.average(lr_value, "the rotation loss");
        lt_value = world.average(lt_value, "the translation loss");
      }
      rot_sum += lr_value;
      trans_sum += lt_value;
    }
    run_eval(val_z, val_rows, val_rot, val_trans);
    CameraPoseEpoch e{epoch,
                      rot_sum / result.steps_per_epoch,
                      trans_sum / result.steps_per_epoch,
                      mse(val_rot, val_targets.rotation),
                      mse(val_trans, val_targets.translation),
                      seconds_since(start)};
    result.epochs.push_back(e);
    if (progress) progress(e);
  }
  result.train_seconds = seconds_since(start);
  run_eval(val_z, val_rows, val_rot, val_trans);
  result.val_predictions = poses_of(val_rot, val_trans, result);

  // The test features, asked for now that training is over, predicted once.
  const std::vector<float> predict_features = test_features ? test_features() : std::vector<float>{};
  if (predict_features.size() % size_t(dim) != 0)
    fail("camera-pose: test features ({} values) are not rows of {}", predict_features.size(), dim);
  const int64_t rows = int64_t(predict_features.size()) / dim;
  std::vector<float> test_rot, test_trans;
  run_eval(result.lsa.transform(predict_features, rows), rows, test_rot, test_trans);
  result.predictions = poses_of(test_rot, test_trans, result);

  if (!model_path.empty() && world.root()) write_camera_pose_model(model_path, c, dim, result, *store, feature_extractor);
  return result;
}

double RelocalizationErrors::median_translation_m() const { return median(translation_m); }
double RelocalizationErrors::median_rotation_deg() const { return median(rotation_deg); }
double RelocalizationErrors::mean_translation_m() const { return mean(translation_m); }
double RelocalizationErrors::mean_rotation_deg() const { return mean(rotation_deg); }
double RelocalizationErrors::rmse_translation_m() const { return metrics::error_stats(translation_m).rms; }
double RelocalizationErrors::rmse_rotation_deg() const { return metrics::error_stats(rotation_deg).rms; }

std::map<std::string, double> report_relocalization(const std::string& split, const std::string& model_name,
                                                    const std::vector<CameraPoseLabel>& truth,
                                                    const std::vector<CameraPoseLabel>& predicted,
                                                    const std::vector<CameraPoseLabel>& train_labels,
                                                    const std::string& prefix) {
  const RelocalizationErrors model = relocalization_errors(truth, predicted);
  const RelocalizationErrors mean =
      relocalization_errors(truth, std::vector<CameraPoseLabel>(truth.size(), mean_pose(train_labels)));
  const std::string title = fmt::format("{} ({} images)", split, truth.size());
  fmt::print(
      "{:<28} median translation  median rotation  mean translation  mean rotation  RMSE translation  RMSE "
      "rotation\n",
      title);
  for (const auto& [name, e] : {std::pair{model_name, &model}, std::pair{std::string("training-set mean pose"), &mean}})
    fmt::print("  {:<26} {:>10.3f} m  {:>12.2f} deg  {:>14.3f} m  {:>10.2f} deg  {:>14.3f} m  {:>10.2f} deg\n", name,
               e->median_translation_m(), e->median_rotation_deg(), e->mean_translation_m(), e->mean_rotation_deg(),
               e->rmse_translation_m(), e->rmse_rotation_deg());
  fmt::print("rotation error is 2 acos(|<q, q^>|)\n");
  return {{prefix + "median_translation_m", model.median_translation_m()},
          {prefix + "median_rotation_deg", model.median_rotation_deg()},
          {prefix + "mean_translation_m", model.mean_translation_m()},
          {prefix + "mean_rotation_deg", model.mean_rotation_deg()},
          {prefix + "rmse_translation_m", model.rmse_translation_m()},
          {prefix + "rmse_rotation_deg", model.rmse_rotation_deg()},
          {prefix + "baseline_median_translation_m", mean.median_translation_m()},
          {prefix + "baseline_median_rotation_deg", mean.median_rotation_deg()}};
}

std::vector<bool> carve_image_sequences(const std::vector<std::string>& image_paths, const ValidationCarve& carve) {
  std::map<std::string, int> sequence_of;
  std::vector<SequenceFrame> frames;
  for (size_t i = 0; i < image_paths.size(); ++i) {
    const std::string dir = std::filesystem::path(image_paths[i]).parent_path().string();
    const int sequence = sequence_of.emplace(dir, int(sequence_of.size())).first->second;
    frames.push_back({sequence, int64_t(i)});
  }
  return carve_validation_chunks(frames, carve);
}

RelocalizationErrors relocalization_errors(const std::vector<CameraPoseLabel>& truth,
                                           const std::vector<CameraPoseLabel>& predicted) {
  if (truth.size() != predicted.size())
    fail("relocalization: {} ground-truth poses but {} predictions", truth.size(), predicted.size());
  RelocalizationErrors e;
  for (size_t i = 0; i < truth.size(); ++i) {
    e.translation_m.push_back(metrics::translation_error_m(truth[i].position_m, predicted[i].position_m));
    e.rotation_deg.push_back(metrics::rotation_error_deg(truth[i].q.normalized(), predicted[i].q.normalized()));
  }
  return e;
}

CameraPoseLabel mean_pose(const std::vector<CameraPoseLabel>& labels) {
  if (labels.empty()) fail("mean pose: no poses");
  CameraPoseLabel m;
  m.position_m.setZero();
  Eigen::Matrix4d scatter = Eigen::Matrix4d::Zero();
  for (const auto& l : labels) {
    m.position_m += l.position_m;
    Eigen::Vector4d q = l.q.normalized().coeffs();
    scatter += q * q.transpose();
  }
  m.position_m /= double(labels.size());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> solver(scatter);
  Eigen::Vector4d top = solver.eigenvectors().col(3);  // eigenvalues ascending
  m.q.coeffs() = top;
  m.q.normalize();
  return m;
}

}  // namespace vkp
