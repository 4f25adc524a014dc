// RMTrack training end to end on a tiny BOP dataset written here (a bumpy sphere rendered into 96x96 frames at
// random poses through the data/ writers): the loss falls, validation runs, and a resumed run repeats the
// uninterrupted one bit for bit.
#include <fmt/ranges.h>
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "data/bop.h"
#include "data/synth.h"
#include "models/rmtrack_geometry.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/parameters.h"
#include "test_support.h"
#include "trainers/io/checkpoint.h"
#include "trainers/io/safetensors.h"
#include "trainers/rmtrack/data.h"
#include "trainers/rmtrack/leave_one_out.h"
#include "trainers/rmtrack/pipeline.h"
#include "trainers/rmtrack/train.h"
#include "trainers/tracking/track.h"

namespace vkp::test {
namespace {

constexpr int kFrame = 96;

// One object (a 40 mm bumpy sphere, id 1) in `frames` 96x96 images of scene 0 of split "train".
void write_tiny_dataset(const std::string& root, int frames) {
  Mesh sphere = make_bumpy_sphere(2, 40.0, 0.25, 7);
  std::filesystem::create_directories(root + "/models");
  save_ply(sphere, bop::model_path(root, 1));
  bop::ModelInfo info;
  info.diameter_m = 2 * sphere.bounding_radius() * 1e-3;
  info.min_m = Eigen::Vector3d::Constant(-0.05);
  info.size_m = Eigen::Vector3d::Constant(0.1);
  bop::write_models_info(bop::models_info_path(root), {{1, info}});

  RenderSettings settings;
  settings.background = {0.25f, 0.35f, 0.3f};
  Renderer renderer(device(), settings);
  renderer.add_mesh(sphere);
  Eigen::Matrix3d K;
  K << 110, 0, 47.5, 0, 110, 48.5, 0, 0, 1;  // the crop windows (about 45 px) stay inside the frame
  bop::Scene scene;
  scene.dir = bop::scene_dir(root, "train", 0);
  Rng rng(5, "tiny_bop");
  for (int im = 0; im < frames; ++im) {
    bop::GtInstance gt;
    gt.obj_id = 1;
    gt.R_m2c = rmtrack::rotation_from_vector({rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)});
    gt.t_m2c_m = {rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), rng.uniform(0.3, 0.38)};
    scene.gt[im] = {gt};
    bop::CameraInfo cam;
    cam.K = K;
    scene.camera[im] = cam;
    RenderItem item;
    item.mesh = 0;
    std::array<double, 9> R;
    std::array<double, 3> t;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) R[size_t(3 * r + c)] = gt.R_m2c(r, c);
      t[size_t(r)] = gt.t_m2c_m(r) * 1e3;
    }
    item.pose = make_pose(R, t);
    item.intrinsics = {K(0, 0), K(1, 1), K(0, 2), K(1, 2)};
    RenderedImage image = renderer.render({item}, kFrame, kFrame)[0];
    data::ImageU8 rgb(kFrame, kFrame, 3);
    for (int i = 0; i < kFrame * kFrame; ++i)
      for (int c = 0; c < 3; ++c)
        rgb.pixels[size_t(3 * i + c)] = uint8_t(std::lround(255.0f * image.rgb[size_t(c * kFrame * kFrame + i)]));
    bop::write_rgb(fmt::format("{}/rgb/{:06d}.png", scene.dir, im), rgb);
  }
  bop::write_scene(scene.dir, scene);
}

class RmtrackTrain : public TempDirTest {
 protected:
  // One item per sample of `data`, the frame's object at its ground-truth pose (the training target too).
  static std::vector<RmtrackItem> items_at_ground_truth(RmtrackDataset& data) {
    std::vector<RmtrackItem> items;
    for (const RmtrackSample& s : data.samples()) {
      RmtrackItem it = item_from(data, s, s.gt);
      it.target = s.gt;
      items.push_back(it);
    }
    return items;
  }

  // The item that refines sample `s`'s object from `source` (no training target).
  static RmtrackItem item_from(RmtrackDataset& data, const RmtrackSample& s, const rmtrack::Pose& source) {
    RmtrackItem it;
    it.mesh = data.object(s.obj_id).mesh;
    it.source = source;
    it.K = s.K;
    it.diameter_m = data.object(s.obj_id).diameter_m;
    it.frame = data.frame(s.rgb_path);
    return it;
  }

  // A pipeline over `data`'s frames, batch 4, training or not.
  static RmtrackPipelineOptions pipeline_options(const RmtrackDataset& data, bool training) {
    RmtrackPipelineOptions o;
    o.batch = 4;
    o.frame_width = data.width();
    o.frame_height = data.height();
    o.training = training;
    return o;
  }

  RmtrackTrainConfig config() {
    RmtrackTrainConfig c;
    c.dataset = path("bop");
    c.model.input_size = 32;
    c.model.stem_channels = {8, 16};
    c.model.vit.depth = 1;
    c.model.vit.width = 32;
    c.model.vit.mlp_dim = 64;
    c.model.vit.heads = 2;
    c.batch = 4;
    c.lr = 2e-3;
    c.val_carve.fraction = 0.2;  // one chunk of two images, 4 and 5, held out
    c.val_every = 0;
    c.seed = 2;
    return c;
  }
};

// The whole geometry chain (BOP files, K, view-field window, render at the pose, crop of the frame): at the
// ground-truth pose the object's pixels in the frame crop (those unlike the plain background) are where the
// rendering draws it.
TEST_F(RmtrackTrain, PipelineCropsTheFrameWhereItRendersTheObject) {
  write_tiny_dataset(path("bop"), 4);
  RmtrackDataset data({.root = path("bop")});
  RmtrackConfig model = config().model;
  RmtrackPipelineOptions o = pipeline_options(data, false);
  RmtrackPipeline pipeline(device(), std::make_shared<ParameterStore>(1), data.meshes(), model, o);
  const std::vector<RmtrackItem> items = items_at_ground_truth(data);
  ASSERT_EQ(items.size(), 4u);
  pipeline.run(items);
  const std::vector<float> rendered = pipeline.step().read(pipeline.rendered());
  const std::vector<float> crop = pipeline.step().read(pipeline.frame_crop());
  const size_t hw = 32 * 32;
  const float background[3] = {0.25f, 0.35f, 0.3f};
  for (size_t b = 0; b < 4; ++b) {
    size_t both = 0, either = 0;
    for (size_t i = 0; i < hw; ++i) {
      bool drawn = false, seen = false;
      for (size_t c = 0; c < 3; ++c) {
        drawn = drawn || rendered[(b * 3 + c) * hw + i] > 0.0f;  // the renderer's background is black
        seen = seen || std::abs(crop[(b * 3 + c) * hw + i] - background[c]) > 0.02f;
      }
      both += drawn && seen;
      either += drawn || seen;
    }
    EXPECT_GT(both, 100u) << "item " << b;
    EXPECT_GT(double(both) / double(either), 0.85) << "item " << b;
  }
}

// The self-supervised render-and-compare term (--render-loss-weight): the predicted pose rendered through the
// differentiable renderer against the frame crop. With the pose head at zero the prediction is no change, so the
// term is small where the source pose is the frame's and larger from a perturbed one; it adds to the head's gradient.
TEST_F(RmtrackTrain, RenderLossComparesThePredictedPoseWithTheFrame) {
  write_tiny_dataset(path("bop"), 4);
  RmtrackDataset data({.root = path("bop")});
  RmtrackPipelineOptions o = pipeline_options(data, true);
  o.loss = RmtrackLoss::PointMatching;
  o.optimizer.lr = 0.0;  // the same weights for every run
  std::vector<RmtrackItem> at_gt = items_at_ground_truth(data), perturbed = at_gt;
  Rng rng(3, "render_loss");
  for (RmtrackItem& it : perturbed) it.source = rmtrack::perturb_pose(*it.target, {10.0, 0.015, 0.03, 0.5}, rng);
  auto run = [&](double weight, const std::vector<RmtrackItem>& items) {
    RmtrackPipelineOptions w = o;
    w.render_loss_weight = weight;
    auto store = std::make_shared<ParameterStore>(1);
    RmtrackPipeline pipeline(device(), store, data.meshes(), config().model, w);
    // A zero pose head: the prediction is no change, so the rendered prediction is the source pose.
    const int head = store->find("head.weight"), bias = store->find("head.bias");
    EXPECT_GE(head, 0);
    EXPECT_GE(bias, 0);
    for (int p : {head, bias}) store->write_values(p, std::vector<float>(size_t(store->entry(p).numel), 0.0f));
    pipeline.run(items);
    return std::make_pair(pipeline.render_loss(), store->read_grads(head));
  };
  const auto [at_gt_loss, with_term] = run(1.0, at_gt);
  const auto [perturbed_loss, unused] = run(1.0, perturbed);
  const auto [none, without_term] = run(0.0, at_gt);
  EXPECT_TRUE(std::isfinite(at_gt_loss) && at_gt_loss > 0);
  EXPECT_GT(perturbed_loss, 1.5 * at_gt_loss) << "at the ground truth " << at_gt_loss;
  EXPECT_EQ(none, 0.0f);
  double differ = 0, scale = 0;
  for (size_t i = 0; i < with_term.size(); ++i) {
    differ = std::max(differ, double(std::abs(with_term[i] - without_term[i])));
    scale = std::max(scale, double(std::abs(without_term[i])));
  }
  EXPECT_GT(differ, 1e-3 * scale) << "the term does not reach the pose head's gradient";
}

// The network learns more than a constant: on the same last fifty batches its loss is below that of predicting "no
// change" (the zero label; the perturbations are zero-mean, so the best constant is within noise of it) by more
// than three standard errors of the per-step paired difference and by at least 40% (measured: 6.8 standard errors,
// 61% below: 0.19 against 0.49), and on the two held-out images one iteration halves the perturbed start's ADD(-S)
// (measured: 33 -> 13 mm).
TEST_F(RmtrackTrain, LossFallsAndValidationRuns) {
  write_tiny_dataset(path("bop"), 10);
  RmtrackTrainConfig c = config();
  c.steps = 300;
  RmtrackTrainResult r = train_rmtrack(device(), c);
  ASSERT_EQ(r.losses.size(), 300u);
  ASSERT_EQ(r.zero_prediction_losses.size(), 300u);
  EXPECT_EQ(r.train_samples, 8u);
  EXPECT_EQ(r.val_samples, 2u);
  // Batches of 4 with fresh perturbations are noisy: the first ten steps against the last fifty. Predicting zero
  // scores about 0.4 here (mostly the z label, sd 10 x 0.05 m / 0.34 m); the start is above that.
  double first = 0, last = 0, zero = 0, sq = 0;
  for (size_t i = 0; i < 10; ++i) first += r.losses[i] / 10;
  for (size_t i = 250; i < 300; ++i) {
    last += r.losses[i] / 50;
    zero += r.zero_prediction_losses[i] / 50;
    sq += (r.zero_prediction_losses[i] - r.losses[i]) * (r.zero_prediction_losses[i] - r.losses[i]);
  }
  EXPECT_LT(last, 0.5 * first) << "first ten " << first << ", last fifty " << last;
  const double gap = zero - last, se = std::sqrt((sq / 50 - gap * gap) / 49);
  EXPECT_GT(gap, 3 * se) << "last fifty " << last << ", predicting no change " << zero << " on the same batches";
  EXPECT_LT(last, 0.6 * zero) << "last fifty " << last << ", predicting no change " << zero;
  ASSERT_EQ(r.validations.size(), 1u);
  EXPECT_EQ(r.validations[0].frames, 2u);
  EXPECT_GT(r.validations[0].mean_add_initial_m, 0.0);
  EXPECT_LT(r.validations[0].mean_add_refined_m, 0.6 * r.validations[0].mean_add_initial_m);
}

// Validation scenes of the training split leave the training scenes; one that is also asked to train is refused.
TEST_F(RmtrackTrain, ValidationScenesOfTheTrainingSplitAreNotTrainedOn) {
  synth::SequenceSynthConfig s;
  s.width = 128;
  s.height = 96;
  s.fx = s.fy = 140;
  s.cx = 64;
  s.cy = 48;
  s.frames = 4;
  s.obj_ids = {1, 2, 3};
  synth::generate_sequence(path("seq"), s, device());  // scene k shows object k + 1
  RmtrackTrainConfig c = config();
  c.dataset = path("seq");
  c.split = s.split;
  c.val_scenes = {1};
  c.val_every = 0;
  c.steps = 1;
  const RmtrackTrainResult r = train_rmtrack(device(), c);
  EXPECT_EQ(r.train_samples, 8u);  // scenes 0 and 2
  EXPECT_EQ(r.val_samples, 4u);
  c.scenes = {0, 1};
  expect_error([&] { train_rmtrack(device(), c); }, {"scene 1 is both a training and a validation scene"});
}

// The device's loss of a training step under each loss kind equals the float64 host loss of the same step's
// predictions (read back before Adam moves the weights): points, diameters, poses and labels reach the graph as
// models/rmtrack_loss.h says. The host's zero-prediction loss is that of an all-zero prediction.
TEST_F(RmtrackTrain, PointMatchingLossOnTheDeviceMatchesTheHostFormula) {
  write_tiny_dataset(path("bop"), 4);
  RmtrackDataset data({.root = path("bop")});
  Rng rng(3, "pm-test");
  for (RmtrackLoss kind : {RmtrackLoss::Label, RmtrackLoss::PointMatching, RmtrackLoss::Both}) {
    RmtrackPipelineOptions o = pipeline_options(data, true);
    o.loss = kind;
    o.loss_points = 17;
    RmtrackPipeline pipeline(device(), std::make_shared<ParameterStore>(1), data.meshes(), config().model, o);
    std::vector<RmtrackItem> items = items_at_ground_truth(data);
    for (RmtrackItem& it : items) it.source = rmtrack::perturb_pose(*it.target, {}, rng);
    const double device_loss = pipeline.run(items);
    const std::vector<rmtrack::Label> predicted = pipeline.predictions();
    const std::vector<Eigen::Vector3d> points = sample_model_points(data.meshes().mesh(0), 17);
    double host_loss = 0, zero_loss = 0;
    for (size_t b = 0; b < items.size(); ++b) {
      const RmtrackItem& it = items[b];
      const rmtrack::Label label = rmtrack::relative_pose_label(it.source, *it.target);
      for (size_t k = 0; k < 6; ++k) {
        const double s = k < 3 ? 1.0 : config().model.translation_output_scale;
        const double e = (predicted[b][k] - label[k]) * s;
        if (kind != RmtrackLoss::PointMatching)
          host_loss += e * e / 24.0, zero_loss += label[k] * s * label[k] * s / 24.0;
      }
      if (kind != RmtrackLoss::Label) {
        host_loss += point_matching_error(it.source, predicted[b], *it.target, points, it.diameter_m) / 4.0;
        zero_loss += point_matching_error(it.source, rmtrack::Label{}, *it.target, points, it.diameter_m) / 4.0;
      }
    }
    EXPECT_NEAR(device_loss, host_loss, 1e-4 * host_loss) << rmtrack_loss_name(kind);
    EXPECT_NEAR(pipeline.zero_prediction_loss(items), zero_loss, 1e-12 * zero_loss) << rmtrack_loss_name(kind);
    EXPECT_GT(zero_loss, 0.0);
  }
}

// A synthetic frame is the object rendered at the target pose, lit, over the background crop: with the target at
// the source pose and the background window at the source window, the object's pixels hold the rendering times
// the light (clamped to 1) and the others the real frame crop of a non-synthetic item; unselected items are
// untouched.
TEST_F(RmtrackTrain, SyntheticFramesRenderTheTargetOverTheBackgroundCrop) {
  write_tiny_dataset(path("bop"), 4);
  RmtrackDataset data({.root = path("bop")});
  RmtrackPipelineOptions o = pipeline_options(data, true);
  o.synthetic_frames = true;
  const RmtrackConfig model = config().model;
  RmtrackPipeline pipeline(device(), std::make_shared<ParameterStore>(1), data.meshes(), model, o);
  std::vector<RmtrackItem> items = items_at_ground_truth(data);
  ASSERT_EQ(items.size(), 4u);
  const std::array<double, 3> light = {0.6, 1.0, 1.8};
  for (size_t b : {1u, 3u}) {
    const rmtrack::ViewFieldWindow w =
        rmtrack::view_field_crop(items[b].source.t_m, items[b].K, items[b].diameter_m, o.crop_scale);
    items[b].synthetic = RmtrackSyntheticFrame{{w.x0, w.y0, w.width, w.height}, light};
  }
  pipeline.run(items);
  const std::vector<float> crop = pipeline.step().read(pipeline.frame_crop());
  const std::vector<float> rendered = pipeline.step().read(pipeline.rendered());
  std::vector<RmtrackItem> real = items;
  for (RmtrackItem& it : real) it.synthetic.reset();
  pipeline.run(real);
  const std::vector<float> real_crop = pipeline.step().read(pipeline.frame_crop());
  const size_t hw = size_t(model.input_size) * size_t(model.input_size);
  for (size_t b = 0; b < 4; ++b) {
    size_t object_pixels = 0, changed = 0;
    for (size_t i = 0; i < hw; ++i) {
      bool drawn = false;
      for (size_t c = 0; c < 3; ++c) drawn = drawn || rendered[(b * 3 + c) * hw + i] > 0.0f;
      object_pixels += drawn;
      for (size_t c = 0; c < 3; ++c) {
        const size_t k = (b * 3 + c) * hw + i;
        // Blending (a + s (b - a), float32) may move the last bit; unselected items stay exact.
        if (b % 2 == 0) {
          EXPECT_EQ(crop[k], real_crop[k]) << "item " << b << " pixel " << i;
        } else if (!drawn) {
          EXPECT_NEAR(crop[k], real_crop[k], 1e-6) << "item " << b << " pixel " << i;  // the background crop
        } else {
          EXPECT_NEAR(crop[k], std::min(1.0f, float(light[c]) * rendered[k]), 1e-6) << "item " << b << " pixel " << i;
          changed += crop[k] != real_crop[k];
        }
      }
    }
    EXPECT_GT(object_pixels, 100u) << "item " << b;
    if (b % 2) {
      EXPECT_GT(changed, object_pixels) << "item " << b;  // the light differs from the frame's
    }
  }
  // A step without synthetic frames refuses items that carry one.
  o.synthetic_frames = false;
  RmtrackPipeline plain(device(), std::make_shared<ParameterStore>(1), data.meshes(), model, o);
  expect_error([&] { plain.run(items); }, {"item 1 has a synthetic frame"});
}

TEST(RmtrackSchedule, WarmsUpLinearlyThenFollowsHalfACosineToOnePercent) {
  RmtrackTrainConfig c;
  c.lr = 1e-3;
  c.steps = 1001;
  c.warmup_steps = 10;
  EXPECT_DOUBLE_EQ(rmtrack_learning_rate(c, 0), 1e-4);  // a tenth of the warm-up, the cosine at its start
  EXPECT_NEAR(rmtrack_learning_rate(c, 4), 1e-3 * 0.5, 1e-6);
  EXPECT_NEAR(rmtrack_learning_rate(c, 500), 1e-3 * (0.01 + 0.99 * 0.5), 1e-12);  // half way: cos = 0
  EXPECT_NEAR(rmtrack_learning_rate(c, 1000), 1e-5, 1e-15);                       // the last step: 1%
  for (int s = 11; s < 1000; ++s) EXPECT_LT(rmtrack_learning_rate(c, s + 1), rmtrack_learning_rate(c, s));
  c.lr_schedule = RmtrackTrainConfig::LrSchedule::Constant;
  EXPECT_DOUBLE_EQ(rmtrack_learning_rate(c, 2), 3e-4);
  EXPECT_DOUBLE_EQ(rmtrack_learning_rate(c, 9), 1e-3);
  EXPECT_DOUBLE_EQ(rmtrack_learning_rate(c, 1000), 1e-3);
  c.warmup_steps = 0;
  EXPECT_DOUBLE_EQ(rmtrack_learning_rate(c, 0), 1e-3);
}

// Also the exported samples (--export-samples): the resumed run appends to the interrupted run's file, which then
// equals the uninterrupted run's byte for byte; and the labels in it are the ones trained on (their mean square,
// with the translation scale, is the zero-prediction loss the run reports).
TEST_F(RmtrackTrain, ResumeRepeatsTheUninterruptedRunBitForBit) {
  write_tiny_dataset(path("bop"), 10);
  RmtrackTrainConfig c = config();
  c.val_carve.fraction = 0;
  // The cosine schedule spans --steps, so a 6-step run is not the first half of a 12-step one; with the constant
  // schedule (warm-up included) it is, which is what an interruption and resume looks like.
  c.lr_schedule = RmtrackTrainConfig::LrSchedule::Constant;
  c.warmup_steps = 4;
  c.steps = 12;
  c.export_samples = path("whole.f32");
  const RmtrackTrainResult whole = train_rmtrack(device(), c);
  c.steps = 6;
  c.checkpoint = path("ck.safetensors");
  c.export_samples = path("resumed.f32");
  const RmtrackTrainResult half = train_rmtrack(device(), c);
  c.steps = 12;
  c.checkpoint.clear();
  c.resume = path("ck.safetensors");
  const RmtrackTrainResult resumed = train_rmtrack(device(), c);
  ASSERT_EQ(resumed.first_step, 6);
  ASSERT_EQ(resumed.losses.size(), 6u);
  for (size_t i = 0; i < 6; ++i) {
    ASSERT_EQ(std::memcmp(&half.losses[i], &whole.losses[i], sizeof(float)), 0) << "step " << i;
    ASSERT_EQ(std::memcmp(&resumed.losses[i], &whole.losses[6 + i], sizeof(float)), 0) << "step " << 6 + i;
  }
  auto read_floats = [](const std::string& file) {
    std::ifstream in(file, std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::vector<float> out(bytes.size() / sizeof(float));
    std::memcpy(out.data(), bytes.data(), out.size() * sizeof(float));
    return out;
  };
  const std::vector<float> exported = read_floats(path("whole.f32"));
  const size_t image = 4 * 3 * 32 * 32, per_step = 2 * image + 4 * 6;
  ASSERT_EQ(exported.size(), 12 * per_step);
  EXPECT_TRUE(read_floats(path("resumed.f32")) == exported);
  double zero_loss = 0;
  for (size_t s = 0; s < 12; ++s) {
    const float* step = exported.data() + s * per_step;
    for (size_t i = 0; i < image; ++i) ASSERT_TRUE(step[i] >= 0.0f && step[i] <= 1.0f) << "frame crop, step " << s;
    double drawn = 0;
    for (size_t i = 0; i < image; ++i) drawn += step[image + i] > 0.0f;
    EXPECT_GT(drawn, 0.05 * double(image)) << "rendering, step " << s;
    double sq = 0;
    for (size_t k = 0; k < 24; ++k) {
      const double v = step[2 * image + k] * (k % 6 < 3 ? 1.0 : c.model.translation_output_scale);
      sq += v * v;
    }
    zero_loss += sq / 24 / 12;
  }
  EXPECT_NEAR(zero_loss, whole.zero_prediction_loss, 1e-5 * whole.zero_prediction_loss);
  // A different perturbation spread is a different run: resuming with it is refused.
  c.perturbation.rotation_deg = 10;
  expect_error([&] { train_rmtrack(device(), c); }, {"rotation_deg"});
}

// The tracker chains the network frame to frame: each frame's pose is the checkpoint's network applied to the
// previous frame's pose (replayed here with a pipeline of its own), and the reported errors are the ADD of the
// reported poses and of the initial pose held fixed.
TEST_F(RmtrackTrain, TrackerChainsTheNetworkFrameToFrameAndScoresTheHeldPose) {
  write_tiny_dataset(path("bop"), 4);
  RmtrackTrainConfig c = config();
  c.val_carve.fraction = 0;
  c.steps = 3;
  c.checkpoint = path("ck.safetensors");
  train_rmtrack(device(), c);
  RmtrackDataset data({.root = path("bop"), .split = "train", .scenes = {0}, .min_visib_fract = 0.0});
  RmtrackTrackOptions o;
  o.iterations = 1;
  o.seed = 3;
  const RmtrackTrackResult r = track_rmtrack(device(), c.checkpoint, data, 0, o);
  ASSERT_EQ(r.poses.size(), 4u);
  EXPECT_EQ(r.obj_id, 1);
  EXPECT_NEAR(r.diameter_m, data.object(1).diameter_m, 1e-12);

  auto store = std::make_shared<ParameterStore>(0);
  RmtrackPipelineOptions po;
  po.batch = 1;
  po.frame_width = kFrame;
  po.frame_height = kFrame;
  RmtrackPipeline pipeline(device(), store, data.meshes(), c.model, po);
  load_checkpoint(c.checkpoint, *store, nullptr);
  const metrics::Points& points = data.object(1).points->points();
  rmtrack::Pose previous = r.initial;
  for (size_t i = 0; i < 4; ++i) {
    const RmtrackSample& s = data.samples()[i];
    ASSERT_EQ(r.poses[i].im_id, s.im_id);
    const RmtrackItem item = item_from(data, s, previous);
    pipeline.run({item});
    const rmtrack::Pose expected = pipeline.refined({item})[0];
    EXPECT_LT((r.poses[i].R - expected.R).norm(), 1e-9) << "frame " << i;
    EXPECT_LT((r.poses[i].t_m - expected.t_m).norm(), 1e-9) << "frame " << i;
    const rmtrack::Pose reported{r.poses[i].R, r.poses[i].t_m};
    EXPECT_NEAR(r.error_m[i], metrics::add_m(points, s.gt, reported), 1e-12);
    EXPECT_NEAR(r.error_fixed_m[i], metrics::add_m(points, s.gt, r.initial), 1e-12);
    previous = reported;
  }
  EXPECT_GT(r.mean_error_m(true), 0.0);
  expect_error([&] { track_rmtrack(device(), c.checkpoint, data, 7, o); }, {"object 7"});
  expect_error([&] { track_rmtrack(device(), path("missing.safetensors"), data, 0, o); }, {"missing.safetensors"});
}

// With --align, every frame's network refinement is followed by render-and-compare alignment steps (replayed
// here with a pipeline and an aligner of their own), and on a synthetic sequence of the patterned drill the
// alignment alone keeps every frame under 0.1d, where holding the first pose does not.
TEST_F(RmtrackTrain, TrackerAlignsEachFrameAfterTheNetwork) {
  const std::string root = path("seq");
  synth::SequenceSynthConfig s;
  s.width = 320;
  s.height = 240;
  s.fx = s.fy = 286;
  s.cx = 159.5;
  s.cy = 119.5;
  s.frames = 12;
  s.obj_ids = {6};
  synth::generate_sequence(root, s, device());
  RmtrackTrainConfig c = config();
  c.dataset = root;
  c.split = "test";
  c.val_carve.fraction = 0;
  c.steps = 2;
  c.checkpoint = path("ck.safetensors");
  train_rmtrack(device(), c);
  RmtrackDataset data({.root = root, .split = "test", .scenes = {0}, .min_visib_fract = 0.0});
  const RmtrackObject& object = data.object(6);

  RmtrackTrackOptions o;
  o.iterations = 0;
  o.align_steps = 3;
  o.seed = 4;
  const RmtrackTrackResult alone = track_rmtrack(device(), c.checkpoint, data, 0, o);
  ASSERT_EQ(alone.poses.size(), 12u);
  EXPECT_EQ(alone.align_unsolved, 0u);
  EXPECT_EQ(alone.accuracy(0.1), 1.0);
  EXPECT_LT(alone.mean_error_m(), 0.04 * object.diameter_m);
  EXPECT_LT(alone.accuracy(0.1, true), 0.5);  // the drill moves off its first pose within the 12 frames

  o.iterations = 1;
  const RmtrackTrackResult both = track_rmtrack(device(), c.checkpoint, data, 0, o);
  ASSERT_EQ(both.poses.size(), 12u);
  auto store = std::make_shared<ParameterStore>(0);
  RmtrackPipelineOptions po;
  po.batch = 1;
  po.frame_width = s.width;
  po.frame_height = s.height;
  RmtrackPipeline pipeline(device(), store, data.meshes(), c.model, po);
  load_checkpoint(c.checkpoint, *store, nullptr);
  RenderAligner aligner(device(), data.meshes().mesh(object.mesh), object.diameter_m);
  rmtrack::Pose previous = both.initial;
  for (size_t i = 0; i < both.poses.size(); ++i) {
    const RmtrackSample& f = data.samples()[i];
    const RmtrackItem item = item_from(data, f, previous);
    pipeline.run({item});
    const rmtrack::Pose expected =
        aligner.align(pipeline.refined({item})[0], f.K, *item.frame, s.width, s.height, 3).pose;
    EXPECT_LT((both.poses[i].R - expected.R).norm(), 1e-9) << "frame " << i;
    EXPECT_LT((both.poses[i].t_m - expected.t_m).norm(), 1e-9) << "frame " << i;
    previous = {both.poses[i].R, both.poses[i].t_m};
  }
  // Every third frame: frames 0, 3, 6 and 9, the motion between them three times the sequence's.
  o.frame_step = 3;
  const RmtrackTrackResult third = track_rmtrack(device(), c.checkpoint, data, 0, o);
  ASSERT_EQ(third.poses.size(), 4u);
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(third.poses[i].im_id, data.samples()[3 * i].im_id);
  o.frame_step = 0;
  expect_error([&] { track_rmtrack(device(), c.checkpoint, data, 0, o); }, {"frame step 0"});
  o.frame_step = 1;
  o.iterations = 0;
  o.align_steps = 0;
  expect_error([&] { track_rmtrack(device(), c.checkpoint, data, 0, o); }, {"at least one"});
}

// DeepIM's auxiliary flow loss: training with it learns the flow of the rendering's pixels to the frame (the loss
// ends well under what predicting no flow scores on the same steps), the checkpoint records the flow head, and
// the tracker, which never reads the flow, rebuilds the model from it and loads every tensor.
TEST_F(RmtrackTrain, FlowLossLearnsTheFlowAndTheTrackerLoadsTheFlowHead) {
  write_tiny_dataset(path("bop"), 10);
  RmtrackTrainConfig c = config();
  c.steps = 600;
  c.flow_loss_weight = 1.0;
  c.model.stem_kernels = {5, 3, 3};
  c.val_every = 600;
  c.checkpoint = path("flow.safetensors");
  const RmtrackTrainResult r = train_rmtrack(device(), c);
  ASSERT_EQ(r.flow_losses.size(), 600u);
  // Its validation also scores the flow solvers' poses.
  ASSERT_FALSE(r.validations.empty());
  const RmtrackValidation& v = r.validations.back();
  ASSERT_EQ(v.flow_solvers.size(), 2u);
  EXPECT_EQ(v.flow_solvers[0].solver, rmtrack::PoseSolver::Flow);
  EXPECT_EQ(v.flow_solvers[1].solver, rmtrack::PoseSolver::FlowPnp);
  for (const RmtrackValidation::SolverScore& f : v.flow_solvers) {
    EXPECT_GE(f.accuracy, 0.0);
    EXPECT_LE(f.accuracy, 1.0);
    EXPECT_TRUE(std::isfinite(f.mean_add_m) && f.mean_add_m > 0) << rmtrack::pose_solver_name(f.solver);
    EXPECT_TRUE(std::isfinite(f.mean_rotation_deg) && std::isfinite(f.mean_translation_m));
  }
  double last = 0;
  for (size_t i = 500; i < 600; ++i) last += r.flow_losses[i] / 100;
  EXPECT_GT(r.zero_flow_loss, 0.05);  // the perturbations move the object by pixels: the target is not zeros
  EXPECT_LT(last, 0.6 * r.zero_flow_loss) << "last hundred " << last << ", no flow " << r.zero_flow_loss;
  const RmtrackCheckpointConfig saved = read_rmtrack_checkpoint_config(c.checkpoint);
  EXPECT_TRUE(saved.model.flow_head);
  EXPECT_EQ(saved.model.stem_kernels, (std::array<int64_t, 3>{5, 3, 3}));
  RmtrackDataset data({.root = path("bop"), .split = "train", .scenes = {0}, .min_visib_fract = 0.0});
  RmtrackTrackOptions o;
  o.iterations = 1;
  EXPECT_EQ(track_rmtrack(device(), c.checkpoint, data, 0, o).poses.size(), 10u);
  // The flow solvers track with it; each iteration is solved or counted as falling back to the pose head.
  for (auto solver : {RmtrackTrackOptions::Solver::Flow, RmtrackTrackOptions::Solver::FlowPnp}) {
    o.solver = solver;
    const RmtrackTrackResult t = track_rmtrack(device(), c.checkpoint, data, 0, o);
    ASSERT_EQ(t.poses.size(), 10u);
    for (double e : t.error_m) EXPECT_TRUE(std::isfinite(e));
    EXPECT_LE(t.unsolved, 10u);
  }
  RmtrackTrainConfig no_head = config();
  no_head.steps = 1;
  no_head.val_carve.fraction = 0;
  no_head.checkpoint = path("plain.safetensors");
  train_rmtrack(device(), no_head);
  expect_error([&] { track_rmtrack(device(), no_head.checkpoint, data, 0, o); }, {"flow solver", "no flow head"});
  RmtrackPipelineOptions po;
  po.batch = 1;
  po.frame_width = po.frame_height = kFrame;
  po.training = true;
  po.flow_loss_weight = 1.0;
  expect_error(
      [&] { RmtrackPipeline(device(), std::make_shared<ParameterStore>(1), data.meshes(), no_head.model, po); },
      {"flow head"});
}

// Leave-one-out on synthetic sequences of three objects (train) and two (test): the model that never saw an object
// trained on exactly the scenes without it (its checkpoint's config says so), both models tracked every frame of
// the object's test scene, a second run reuses the finished checkpoints, and objects without a test scene or
// with nothing left to train on are refused by name.
TEST_F(RmtrackTrain, LeaveOneOutTrainsWithoutEachObjectAndTracksIt) {
  const std::string root = path("seq");
  synth::SequenceSynthConfig s;
  s.width = 128;
  s.height = 96;
  s.fx = s.fy = 140;
  s.cx = 64;
  s.cy = 48;
  s.frames = 6;
  s.obj_ids = {1, 2};
  s.split = "test";
  synth::generate_sequence(root, s, device());
  s.obj_ids = {1, 2, 3};
  s.split = "train";
  s.seed = 1;
  synth::generate_sequence(root, s, device());

  LeaveOneOutConfig c;
  c.train = config();
  c.train.dataset = root;
  c.train.val_carve.fraction = 0;
  c.train.steps = 4;
  c.out_dir = path("loo");
  c.thresholds = {0.1, 0.5};
  std::vector<std::string> log;
  LeaveOneOutCallbacks cb;
  cb.log = [&](const std::string& line) { log.push_back(line); };
  const LeaveOneOutResult r = rmtrack_leave_one_out(device(), c, cb);
  ASSERT_EQ(r.objects.size(), 2u);
  for (const LeaveOneOutObject& o : r.objects) {
    EXPECT_EQ(o.trained.poses.size(), 6u);
    EXPECT_EQ(o.untrained.poses.size(), 6u);
    EXPECT_EQ(o.trained.obj_id, o.obj_id);
    // generate_sequence writes scene k for the k-th object of obj_ids.
    std::vector<int> expected;
    for (int scene = 0; scene < 3; ++scene)
      if (scene != o.obj_id - 1) expected.push_back(scene);
    EXPECT_EQ(o.train_scenes, expected) << "object " << o.obj_id;
    const SafeTensorsFile file =
        SafeTensorsFile::read(c.out_dir + "/without_obj_" + std::to_string(o.obj_id) + ".safetensors");
    const nlohmann::json saved = nlohmann::json::parse(file.metadata.at("config"));
    EXPECT_EQ(saved.at("scenes").get<std::vector<int>>(), expected);
    EXPECT_EQ(file.metadata.at("step"), "4");
  }
  const nlohmann::json all =
      nlohmann::json::parse(SafeTensorsFile::read(c.out_dir + "/all_objects.safetensors").metadata.at("config"));
  EXPECT_EQ(all.at("scenes").get<std::vector<int>>(), (std::vector<int>{0, 1, 2}));
  const nlohmann::json report = nlohmann::json::parse(std::ifstream(c.out_dir + "/leave_one_out.json"));
  ASSERT_EQ(report.size(), 2u);
  EXPECT_NEAR(report[0]["accuracy"][1]["untrained"].get<double>(), r.objects[0].untrained.accuracy(0.5), 1e-12);
  const std::string table = format_leave_one_out_table(r, c.thresholds);
  EXPECT_NE(table.find("obj 1"), std::string::npos) << table;
  EXPECT_NE(table.find("0.50d"), std::string::npos) << table;

  log.clear();
  rmtrack_leave_one_out(device(), c, cb);
  size_t reused = 0;
  for (const std::string& line : log) reused += line.find("reusing") != std::string::npos;
  EXPECT_EQ(reused, 3u) << fmt::format("{}", fmt::join(log, "\n"));

  c.objects = {3};
  expect_error([&] { rmtrack_leave_one_out(device(), c); }, {"object 3", "test"});
  c.objects = {1};
  c.train.scenes = {0};
  expect_error([&] { rmtrack_leave_one_out(device(), c); }, {"object 1", "nothing is left"});
}

}  // namespace
}  // namespace vkp::test
