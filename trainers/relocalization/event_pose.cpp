#include "trainers/relocalization/event_pose.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>

#include "data/event_camera.h"
#include "data/event_image.h"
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
#include "trainers/common/schedules.h"
#include "trainers/common/sharded_eval.h"

namespace vkp {

namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

Eigen::Vector3d euler_xyz_from_quaternion(const Eigen::Quaterniond& q) {
  const Eigen::Matrix3d R = q.normalized().toRotationMatrix();
  return {std::atan2(R(2, 1), R(2, 2)), std::asin(std::clamp(-R(2, 0), -1.0, 1.0)), std::atan2(R(1, 0), R(0, 0))};
}

Eigen::Quaterniond quaternion_from_euler_xyz(const Eigen::Vector3d& a) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(a.z(), Eigen::Vector3d::UnitZ()) *
                            Eigen::AngleAxisd(a.y(), Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(a.x(), Eigen::Vector3d::UnitX()));
}

EventPoseSamples load_event_pose_samples(const std::string& sequence_dir, int size) {
  namespace fs = std::filesystem;
  const fs::path dir(sequence_dir);
  auto groundtruth = event_camera::read_groundtruth((dir / "groundtruth.txt").string());
  if (groundtruth.empty()) fail("event-pose: '{}' has no ground-truth poses", (dir / "groundtruth.txt").string());
  data::EventImageConfig ic;
  ic.out_width = ic.out_height = size;
  ic.out_channels = 1;
  EventPoseSamples s;
  s.size = size;
  data::for_each_event_image((dir / "events.txt").string(), groundtruth, ic, [&](const data::EventImageSample& e) {
    for (float v : e.image.pixels) s.images.push_back(uint8_t(std::lround(std::clamp(v, 0.0f, 1.0f) * 255.0f)));
    CameraPoseLabel l;
    l.position_m = Eigen::Vector3d(e.label[0], e.label[1], e.label[2]);
    l.q = Eigen::Quaterniond(e.label[6], e.label[3], e.label[4], e.label[5]);
    s.labels.push_back(l);
    s.t_s.push_back(e.t_s);
  });
  return s;
}

namespace {

// The regression targets: the position standardized by the training samples' mean and spread, the rotation as
// XYZ Euler angles or as a unit quaternion with w >= 0 (w, x, y, z); decode inverts encode.
struct EventPoseTargets {
  RotationHead rotation = RotationHead::Quaternion;
  Eigen::Vector3d t_mean = Eigen::Vector3d::Zero(), t_std = Eigen::Vector3d::Ones();

  static EventPoseTargets fit(const EventPoseSamples& samples, const std::vector<size_t>& train,
                              RotationHead rotation) {
    EventPoseTargets t;
    t.rotation = rotation;
    for (size_t i : train) t.t_mean += samples.labels[i].position_m;
    t.t_mean /= double(train.size());
    t.t_std.setZero();
    for (size_t i : train) t.t_std += (samples.labels[i].position_m - t.t_mean).cwiseAbs2();
    t.t_std = (t.t_std / double(train.size())).cwiseSqrt();
    for (int a = 0; a < 3; ++a)
      if (t.t_std[a] < 1e-9) t.t_std[a] = 1.0;
    return t;
  }

  void encode(const CameraPoseLabel& l, float* out) const {
    for (int a = 0; a < 3; ++a) out[a] = float((l.position_m[a] - t_mean[a]) / t_std[a]);
    if (rotation == RotationHead::Euler) {
      Eigen::Vector3d e = euler_xyz_from_quaternion(l.q);
      for (int a = 0; a < 3; ++a) out[3 + a] = float(e[a]);
    } else {
      Eigen::Quaterniond q = l.q.normalized();
      const double s = q.w() < 0 ? -1.0 : 1.0;
      out[3] = float(s * q.w()), out[4] = float(s * q.x()), out[5] = float(s * q.y()), out[6] = float(s * q.z());
    }
  }

  CameraPoseLabel decode(const float* o) const {
    CameraPoseLabel l;
    for (int a = 0; a < 3; ++a) l.position_m[a] = t_mean[a] + t_std[a] * double(o[a]);
    if (rotation == RotationHead::Euler) {
      l.q = quaternion_from_euler_xyz(Eigen::Vector3d(o[3], o[4], o[5]));
    } else {
      Eigen::Quaterniond q(o[3], o[4], o[5], o[6]);
      l.q = q.norm() > 0 ? q.normalized() : Eigen::Quaterniond::Identity();
    }
    return l;
  }
};

// Batches of event images: samples list[first ..] as [batch, 3, size, size] floats in [0, 1] (the grey image in
// each channel), zeros past the list's end, and their encoded targets when asked.
struct EventPoseBatches {
  const EventPoseSamples& samples;
  const EventPoseTargets& targets;
  int64_t batch = 0, outputs = 0;

  size_t pixels() const { return size_t(samples.size) * size_t(samples.size); }
  void fill(const std::vector<size_t>& list, size_t first, std::vector<float>& images,
            std::vector<float>* encoded) const {
    std::fill(images.begin(), images.end(), 0.0f);
    for (int64_t b = 0; b < batch && first + size_t(b) < list.size(); ++b) {
      const size_t i = list[first + size_t(b)];
      const uint8_t* src = samples.images.data() + i * pixels();
      for (int ch = 0; ch < 3; ++ch)
        for (size_t p = 0; p < pixels(); ++p)
          images[(size_t(b) * 3 + size_t(ch)) * pixels() + p] = float(src[p]) / 255.0f;
      if (encoded) targets.encode(samples.labels[i], encoded->data() + b * outputs);
    }
  }
};

// The evaluation step (dropout off) sharing the training step's parameters: network outputs of a list of samples.
class EventPosePredictor {
 public:
  EventPosePredictor(const std::shared_ptr<Device>& device, std::shared_ptr<ParameterStore> store,
                     const EventPoseTransformerConfig& c, const EventPoseBatches& batches)
      : batches_(batches), graph_(device, Graph::Mode::Capture, std::move(store)) {
    graph_.training = false;
    image_ = graph_.input("event_image", {batches.batch, 3, batches.samples.size, batches.samples.size});
    pose_ = build_event_pose_transformer(graph_, image_, c).pose;
    graph_.retain(pose_);
    step_ = std::make_unique<CompiledStep>(graph_.compile());
  }

  // Data-parallel: each rank runs every ranks-th batch; every rank gets all the outputs.
  std::vector<float> outputs(const std::vector<size_t>& list) {
    const size_t batch = size_t(batches_.batch), width = size_t(batches_.outputs);
    std::vector<float> images(batch * 3 * batches_.pixels()), out;
    const std::vector<std::vector<float>> per_batch =
        sharded_batches((list.size() + batch - 1) / batch, "event-pose outputs", [&](size_t k) {
          const size_t first = k * batch;
          batches_.fill(list, first, images, nullptr);
          step_->upload(image_, images);
          step_->run();
          std::vector<float> p = step_->read(pose_);
          p.resize(std::min(batch, list.size() - first) * width);
          return p;
        });
    for (const std::vector<float>& p : per_batch) out.insert(out.end(), p.begin(), p.end());
    return out;
  }

  std::vector<CameraPoseLabel> poses(const std::vector<size_t>& list) {
    const std::vector<float> p = outputs(list);
    std::vector<CameraPoseLabel> out;
    for (size_t k = 0; k < list.size(); ++k)
      out.push_back(batches_.targets.decode(p.data() + k * size_t(batches_.outputs)));
    return out;
  }

  // The mean squared error of the outputs against the encoded targets of `list`.
  double loss(const std::vector<size_t>& list) {
    const std::vector<float> p = outputs(list);
    const size_t width = size_t(batches_.outputs);
    std::vector<float> t(width);
    double sum = 0;
    for (size_t v = 0; v < list.size(); ++v) {
      batches_.targets.encode(batches_.samples.labels[list[v]], t.data());
      for (size_t o = 0; o < width; ++o) sum += std::pow(double(p[v * width + o]) - t[o], 2);
    }
    return sum / double(list.size() * width);
  }

 private:
  const EventPoseBatches& batches_;
  Graph graph_;
  Tensor image_, pose_;
  std::unique_ptr<CompiledStep> step_;
};

void check_event_pose_inputs(const EventPoseTransformerConfig& c, const EventPoseSamples& samples,
                             const std::vector<size_t>& train_all, const ValidationCarve& validation) {
  if (train_all.size() < 2) fail("event-pose: {} training samples; at least 2 are needed", train_all.size());
  if (c.batch <= 0 || c.epochs < 0) fail("event-pose: batch {} and epochs {} must be positive", c.batch, c.epochs);
  const size_t pixels = size_t(samples.size) * size_t(samples.size);
  if (samples.images.size() != pixels * samples.labels.size())
    fail("event-pose: {} image bytes for {} samples of {}x{}", samples.images.size(), samples.labels.size(),
         samples.size, samples.size);
  if (!(validation.fraction > 0)) fail("event-pose: the epoch is selected on a validation split; its fraction is 0");
}

}  // namespace

EventPoseTrainResult train_event_pose(const std::shared_ptr<Device>& device, const EventPoseTransformerConfig& c,
                                      const EventPoseSamples& samples, const std::vector<size_t>& train_all,
                                      const std::vector<size_t>& test,
                                      const std::function<void(const EventPoseEpoch&)>& progress,
                                      const ValidationCarve& validation) {
  check_event_pose_inputs(c, samples, train_all, validation);
  // The validation set of the plateau schedule and of the selection: chunks of consecutive samples of the training
  // list, so that a validation image's neighbours in time, near duplicates, are not trained on.
  std::vector<SequenceFrame> frames;
  for (size_t i : train_all) frames.push_back({0, int64_t(i)});
  const std::vector<bool> held = carve_validation_chunks(frames, validation);
  std::vector<size_t> train, val;
  for (size_t k = 0; k < train_all.size(); ++k) (held[k] ? val : train).push_back(train_all[k]);

  EventPoseTrainResult result;
  result.train = train;
  result.val = val;
  result.train_samples = train.size();
  result.val_samples = val.size();
  const int64_t batch = std::min<int64_t>(c.batch, int64_t(train.size()));
  result.batch = int(batch);
  result.steps_per_epoch = int(int64_t(train.size()) / batch);
  const EventPoseTargets targets = EventPoseTargets::fit(samples, train, c.rotation);
  const EventPoseBatches batches{samples, targets, batch, c.pose_outputs()};

  // Data-parallel: each rank trains on the samples at its positions of every global batch; every rank evaluates all.
  World& world = World::get();
  if (batch % world.size() != 0)
    fail("event-pose: batch {} (the global batch) does not divide among {} ranks", batch, world.size());
  const EventPoseBatches rank_batches{samples, targets, batch / world.size(), c.pose_outputs()};

  auto store = std::make_shared<ParameterStore>(c.seed);
  Graph g(device, Graph::Mode::Capture, store);
  g.seed = c.seed;
  Tensor image = g.input("event_image", {rank_batches.batch, 3, samples.size, samples.size});
  Tensor target = g.input("pose_target", {rank_batches.batch, batches.outputs});
  Tensor loss = mse_loss(build_event_pose_transformer(g, image, c).pose, target);
  g.backward(loss);
  Adam adam(g, {.lr = c.lr});
  CompiledStep step = g.compile();
  EventPosePredictor predictor(device, store, c, batches);

  ReduceLROnPlateau plateau(c.lr, {.factor = 0.1, .patience = c.plateau_patience});
  Rng rng(c.seed, "event_pose.order");
  std::vector<float> images(size_t(rank_batches.batch) * 3 * batches.pixels()),
      encoded(size_t(rank_batches.batch * batches.outputs));
  std::vector<size_t> mine;
  auto start = Clock::now();
  EarlyStopping best(c.epochs);    // tracks the lowest validation loss; never stops the run
  std::vector<float> best_values;  // the parameters after that epoch
  for (int epoch = 1; epoch <= c.epochs; ++epoch) {
    for (size_t i = train.size(); i-- > 1;) std::swap(train[i], train[rng.below(i + 1)]);
    double sum = 0;
    for (int s = 0; s < result.steps_per_epoch; ++s) {
      mine.clear();
      for (int64_t b = world.rank(); b < batch; b += world.size()) mine.push_back(train[size_t(s * batch + b)]);
      rank_batches.fill(mine, 0, images, &encoded);
      step.upload(image, images);
      step.upload(target, encoded);
      step.run();
      float value = step.read_scalar(loss);
      if (!std::isfinite(value)) fail("event-pose: loss became {} in epoch {}", value, epoch);
      if (world.distributed()) value = float(world.average(value, fmt::format("the loss of epoch {}", epoch)));
      sum += value;
    }
    const double val_loss = predictor.loss(val);
    EventPoseEpoch e{epoch, sum / result.steps_per_epoch, val_loss, adam.lr(), seconds_since(start)};
    best.update(val_loss);
    if (best.improved()) best_values = store->snapshot();
    adam.set_lr(plateau.step(val_loss));
    result.epochs.push_back(e);
    if (progress) progress(e);
  }
  result.train_seconds = seconds_since(start);
  result.best_epoch = best.best_epoch() + 1;
  // The test set sees the weights of the best validation epoch, not of the last one.
  if (!best_values.empty()) store->restore(best_values);
  result.val_predictions = predictor.poses(val);
  result.predictions = predictor.poses(test);  // the first and only time the test samples are read
  return result;
}

}  // namespace vkp
