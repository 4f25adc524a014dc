// RMTrack's network (shapes, parameter names and count) and its host geometry: the relative-pose label and its
// inverse, the view-field crop window of the RMTrack paper's eqs. 5-8, the DeepIM perturbation. Expected values are
// hand derivations or float64 formulas written here, independent of models/rmtrack_geometry.cpp.
#include "models/rmtrack.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "models/rmtrack_geometry.h"
#include "test_support.h"

namespace vkp::test {
namespace {

RmtrackConfig tiny_config() {
  RmtrackConfig c;
  c.input_size = 16;
  c.stem_channels = {4, 8};
  c.vit.depth = 1;
  c.vit.width = 16;
  c.vit.mlp_dim = 24;
  c.vit.heads = 2;
  return c;
}

TEST(RmtrackModel, OutputShapesParameterNamesAndCount) {
  Graph g(device(), Graph::Mode::Eager);
  const RmtrackConfig c = tiny_config();
  Rmtrack net(g, c);
  Tensor x = g.input("x", {2, 6, 16, 16});
  g.write(x, random_floats(2 * 6 * 16 * 16, 5, 0.0, 1.0));
  EXPECT_EQ(net.stem(x).shape(), (Shape{2, 4, 16}));  // 16 / 8 = 2, so 2 x 2 tokens of width 16
  Tensor y = net(x);
  EXPECT_EQ(y.shape(), (Shape{2, 6}));
  for (float v : g.read(y)) EXPECT_TRUE(std::isfinite(v));

  std::map<std::string, int64_t> params;
  for (Tensor p : g.parameter_tensors()) params[p.name()] = p.numel();
  for (const char* name : {"stem.conv1.weight", "stem.bn1.weight", "stem.bn1.running_var", "stem.conv2.weight",
                           "stem.bn2.bias", "stem.conv3.weight", "stem.conv3.bias", "vit.cls_token",
                           "vit.blocks.0.self_attn.in_proj_weight", "vit.norm.weight", "head.weight", "head.bias"})
    EXPECT_TRUE(params.count(name)) << name;
  EXPECT_FALSE(params.count("stem.conv1.bias"));  // BatchNorm follows: no bias
  int64_t total = 0;
  for (const auto& [name, n] : params) total += n;
  // conv1 6*4*9 + bn1 4*4 + conv2 4*8*9 + bn2 8*4 + conv3 8*16*9 + 16 + cls 16
  // + block (3*16*16 + 48 + 16*16 + 16 + 24*16 + 24 + 16*24 + 16 + 4*16) + final norm 2*16 + head 16*6 + 6
  const int64_t C = 16, M = 24;
  const int64_t stem = 6 * 4 * 9 + 4 * 4 + 4 * 8 * 9 + 8 * 4 + 8 * C * 9 + C;
  const int64_t block = 3 * C * C + 3 * C + C * C + C + M * C + M + C * M + C + 4 * C;
  EXPECT_EQ(total, stem + C + block + 2 * C + C * 6 + 6);
  EXPECT_EQ(total, 3830);
}

TEST(RmtrackModel, ConfigJsonRoundTripsAndDefaultsArePapers) {
  const RmtrackConfig paper = RmtrackConfig::paper();
  EXPECT_EQ(paper.input_size, 112);
  EXPECT_EQ(paper.tokens(), 196);
  EXPECT_EQ(paper.vit.depth, 14);
  EXPECT_EQ(paper.vit.width, 384);
  EXPECT_EQ(paper.vit.mlp_dim, 1152);
  EXPECT_EQ(paper.vit.heads, 6);
  const RmtrackConfig demo = RmtrackConfig::demo();
  const RmtrackConfig back = rmtrack_config_from_json(rmtrack_config_json(demo));
  EXPECT_EQ(rmtrack_config_json(back), rmtrack_config_json(demo));
  EXPECT_EQ(back.vit.width, 128);
  EXPECT_EQ(demo.vit.depth, 2);  // what scripts/demo.sh trains
  expect_error([] { rmtrack_config_from_json("{\"input_size\": 64}"); }, {"rmtrack", "model config"});
  Graph g(device(), Graph::Mode::Eager);
  RmtrackConfig bad = tiny_config();
  bad.input_size = 20;
  expect_error([&] { Rmtrack(g, bad); }, {"input_size 20", "multiple of 8"});
  RmtrackConfig even = tiny_config();
  even.stem_kernels = {7, 4, 3};
  expect_error([&] { Rmtrack(g, even); }, {"stem kernel 4", "odd"});
  // Checkpoints written before the kernel and flow-head fields read as 3 x 3 stems without the flow head.
  nlohmann::json old = nlohmann::json::parse(rmtrack_config_json(demo));
  old.erase("stem_kernels");
  old.erase("flow_head");
  const RmtrackConfig legacy = rmtrack_config_from_json(old.dump());
  EXPECT_EQ(legacy.stem_kernels, (std::array<int64_t, 3>{3, 3, 3}));
  EXPECT_FALSE(legacy.flow_head);
}

// Larger stem kernels keep the token grid (padding k / 2) and change only the stem's weights; the flow head maps
// each patch token to two numbers laid out on the token grid.
TEST(RmtrackModel, StemKernelsAndTheFlowHead) {
  Graph g(device(), Graph::Mode::Eager);
  RmtrackConfig c = tiny_config();
  c.input_size = 24;  // 3 x 3 tokens: not a power of two
  c.stem_kernels = {7, 5, 3};
  c.flow_head = true;
  Rmtrack net(g, c);
  Tensor x = g.input("x", {2, 6, 24, 24});
  g.write(x, random_floats(2 * 6 * 24 * 24, 9, 0.0, 1.0));
  const Rmtrack::Outputs out = net.forward(x);
  EXPECT_EQ(out.pose.shape(), (Shape{2, 6}));
  ASSERT_TRUE(out.flow.valid());
  EXPECT_EQ(out.flow.shape(), (Shape{2, 2, 3, 3}));
  std::map<std::string, Shape> params;
  for (Tensor p : g.parameter_tensors()) params[p.name()] = p.shape();
  EXPECT_EQ(params.at("stem.conv1.weight"), (Shape{4, 6, 7, 7}));
  EXPECT_EQ(params.at("stem.conv2.weight"), (Shape{8, 4, 5, 5}));
  EXPECT_EQ(params.at("flow_head.weight"), (Shape{2, 16}));
  // The flow at token (row 1, column 2) of item 1 is flow_head applied to that token, sequence position 1 + 5.
  const std::vector<float> tokens = g.read(net.vit(net.stem(x)).tokens), flow = g.read(out.flow);
  const std::vector<float> w = g.read(net.flow->weight), b = g.read(net.flow->bias);
  for (int a = 0; a < 2; ++a) {
    double expected = b[size_t(a)];
    for (int k = 0; k < 16; ++k) expected += double(w[size_t(a * 16 + k)]) * tokens[size_t((1 * 10 + 6) * 16 + k)];
    EXPECT_NEAR(flow[size_t(((1 * 2 + a) * 3 + 1) * 3 + 2)], expected, 1e-5) << "axis " << a;
  }
  c.flow_head = false;
  Graph g2(device(), Graph::Mode::Eager);
  EXPECT_FALSE(Rmtrack(g2, c).forward(g2.input("x", {1, 6, 24, 24})).flow.valid());
}

// The pose head on the flattened patch tokens (pose_from_patches): its weight spans every patch token, and the
// pose is that linear map of the tokens in row-major patch order (the class token left out). The config saves it.
TEST(RmtrackModel, PoseHeadOnThePatchTokens) {
  Graph g(device(), Graph::Mode::Eager);
  RmtrackConfig c = tiny_config();
  c.input_size = 24;  // 3 x 3 tokens of width 16
  c.pose_from_patches = true;
  Rmtrack net(g, c);
  Tensor x = g.input("x", {2, 6, 24, 24});
  g.write(x, random_floats(2 * 6 * 24 * 24, 5, 0.0, 1.0));
  const Tensor pose = net(x);
  EXPECT_EQ(pose.shape(), (Shape{2, 6}));
  std::map<std::string, Shape> params;
  for (Tensor p : g.parameter_tensors()) params[p.name()] = p.shape();
  EXPECT_EQ(params.at("head.weight"), (Shape{6, 9 * 16}));
  const std::vector<float> tokens = g.read(net.vit(net.stem(x)).tokens), out = g.read(pose);
  const std::vector<float> w = g.read(net.head.weight), b = g.read(net.head.bias);
  for (int n = 0; n < 2; ++n)
    for (int o = 0; o < 6; ++o) {
      double expected = b[size_t(o)];
      for (int t = 0; t < 9; ++t)
        for (int k = 0; k < 16; ++k)
          expected += double(w[size_t(o * 144 + t * 16 + k)]) * tokens[size_t((n * 10 + 1 + t) * 16 + k)];
      EXPECT_NEAR(out[size_t(n * 6 + o)], expected, 1e-4) << "item " << n << " output " << o;
    }
  EXPECT_TRUE(rmtrack_config_from_json(rmtrack_config_json(c)).pose_from_patches);
  EXPECT_FALSE(rmtrack_config_from_json(rmtrack_config_json(tiny_config())).pose_from_patches);
}

// The cost-volume stem: conv1-2 take 3 channels (run on each image), conv3 embeds the (2d+1)^2 scores and the
// rendering's conv2 features. The tokens depend on which half of the input is the frame (the volume compares the
// rendering's features with the frame's, and the rendering's go on to conv3).
TEST(RmtrackModel, CorrelationStem) {
  Graph g(device(), Graph::Mode::Eager);
  RmtrackConfig c = tiny_config();
  c.input_size = 24;
  c.correlation_displacement = 2;
  Rmtrack net(g, c);
  std::map<std::string, Shape> params;
  for (Tensor p : g.parameter_tensors()) params[p.name()] = p.shape();
  EXPECT_EQ(params.at("stem.conv1.weight"), (Shape{4, 3, 3, 3}));
  EXPECT_EQ(params.at("stem.conv3.weight"), (Shape{16, 8 + 25, 3, 3}));
  Tensor x = g.input("x", {2, 6, 24, 24});
  std::vector<float> v = random_floats(2 * 6 * 24 * 24, 13, 0.0, 1.0);
  g.write(x, v);
  const std::vector<float> tokens = g.read(net.stem(x));
  ASSERT_EQ(tokens.size(), size_t(2 * 9 * 16));
  // Swap the two images of item 0.
  const size_t plane = 24 * 24;
  for (size_t k = 0; k < 3 * plane; ++k) std::swap(v[k], v[3 * plane + k]);
  Tensor swapped = g.input("swapped", {2, 6, 24, 24});
  g.write(swapped, v);
  const std::vector<float> tokens_swapped = g.read(net.stem(swapped));
  double diff = 0;
  for (size_t k = 0; k < 9 * 16; ++k) diff = std::max(diff, double(std::abs(tokens[k] - tokens_swapped[k])));
  EXPECT_GT(diff, 1e-3);
  EXPECT_EQ(rmtrack_config_from_json(rmtrack_config_json(c)).correlation_displacement, 2);
  EXPECT_EQ(rmtrack_config_from_json(rmtrack_config_json(tiny_config())).correlation_displacement, 0);
  c.correlation_displacement = -1;
  Graph g2(device(), Graph::Mode::Eager);
  expect_error([&] { Rmtrack bad(g2, c); }, {"correlation displacement -1"});
}

// Rodrigues' formula R = I + sin(a) [k]x + (1 - cos(a)) [k]x^2, written out.
Eigen::Matrix3d rodrigues(const Eigen::Vector3d& axis, double angle) {
  Eigen::Vector3d k = axis.normalized();
  Eigen::Matrix3d K;
  K << 0, -k.z(), k.y(), k.z(), 0, -k.x(), -k.y(), k.x(), 0;
  return Eigen::Matrix3d::Identity() + std::sin(angle) * K + (1 - std::cos(angle)) * K * K;
}

TEST(RmtrackGeometry, LabelIsTheCameraFrameDeltaAndRoundTrips) {
  Rng rng(11, "rmtrack_test");
  for (int trial = 0; trial < 20; ++trial) {
    rmtrack::Pose src;
    src.R = rodrigues({rng.normal(), rng.normal(), rng.normal()}, rng.uniform(0, 3.0));
    src.t_m = {rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0.3, 1.5)};
    const Eigen::Vector3d axis = Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()).normalized();
    const double angle = rng.uniform(0.01, 2.5);
    const Eigen::Vector3d dt(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1));
    rmtrack::Pose tgt;
    tgt.R = rodrigues(axis, angle) * src.R;  // R_tgt = R_delta R_src
    tgt.t_m = src.t_m + src.t_m.z() * dt;    // label_t = (t_tgt - t_src) / tz_src
    const rmtrack::Label label = rmtrack::relative_pose_label(src, tgt);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(label[size_t(k)], axis[k] * angle, 1e-9) << "trial " << trial;
      EXPECT_NEAR(label[size_t(k + 3)], dt[k], 1e-12) << "trial " << trial;
    }
    const rmtrack::Pose back = rmtrack::apply_pose_label(src, label);
    EXPECT_LT((back.R - tgt.R).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT((back.t_m - tgt.t_m).cwiseAbs().maxCoeff(), 1e-12);
  }
  rmtrack::Pose same;
  same.t_m = {0, 0, 1};
  for (double v : rmtrack::relative_pose_label(same, same)) EXPECT_EQ(v, 0.0);
}

TEST(RmtrackGeometry, ViewFieldCropMatchesHandDerivation) {
  Eigen::Matrix3d K;
  K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  // Object at t = (0.1, 0, 0.5) m, diameter 0.1 m, crop scale 1. Centre (eqs. 5-6): x = 500 * 0.2 + 320 = 420,
  // y = 240. |t| = sqrt(0.26); side s = 500 * 0.1 / sqrt(0.26) = 98.0580676; eq. 7 stretches the width by
  // (0.01 + 0.25) / 0.25 = 1.04 to 101.9803903, eq. 8 leaves the height (ty = 0). The window starts half a
  // window left/up of the centre, plus half a pixel (pixel centres at integers): x0 = 420.5 - 50.9901951.
  rmtrack::ViewFieldWindow w = rmtrack::view_field_crop({0.1, 0.0, 0.5}, K, 0.1, 1.0);
  EXPECT_NEAR(w.width, 101.9803903, 1e-6);
  EXPECT_NEAR(w.height, 98.0580676, 1e-6);
  EXPECT_NEAR(w.x0, 369.5098049, 1e-6);
  EXPECT_NEAR(w.y0, 191.4709662, 1e-6);
  // On the optical axis nothing stretches: fx 600, fy 500, d 0.05 m, scale 2 at 0.5 m: 120 x 100 px at (cx, cy).
  K(0, 0) = 600;
  w = rmtrack::view_field_crop({0.0, 0.0, 0.5}, K, 0.05, 2.0);
  EXPECT_NEAR(w.width, 120.0, 1e-9);
  EXPECT_NEAR(w.height, 100.0, 1e-9);
  EXPECT_NEAR(w.x0, 320.5 - 60.0, 1e-9);
  EXPECT_NEAR(w.y0, 240.5 - 50.0, 1e-9);
  // Both axes off-centre: tx = 0.2, ty = -0.3, tz = 0.6; |t| = 0.7; s_x = 600 * 0.1 / 0.7, s_y = 500 * 0.1 / 0.7.
  w = rmtrack::view_field_crop({0.2, -0.3, 0.6}, K, 0.1, 1.0);
  EXPECT_NEAR(w.width, 600 * 0.1 / 0.7 * (0.04 + 0.36) / 0.36, 1e-9);
  EXPECT_NEAR(w.height, 500 * 0.1 / 0.7 * (0.09 + 0.36) / 0.36, 1e-9);
  EXPECT_NEAR(w.x0 - 0.5 + 0.5 * w.width, 600 * 0.2 / 0.6 + 320, 1e-9);
  EXPECT_NEAR(w.y0 - 0.5 + 0.5 * w.height, 500 * -0.3 / 0.6 + 240, 1e-9);
  expect_error([&] { rmtrack::view_field_crop({0, 0, -1}, K, 0.1, 1.0); }, {"behind the camera"});
}

TEST(RmtrackGeometry, PerturbationHasTheConfiguredSpread) {
  Rng rng(3, "perturb");
  rmtrack::Pose gt;
  gt.t_m = {0.05, -0.02, 0.8};
  rmtrack::Perturbation p;  // DeepIM: 15 deg, 1 cm, 5 cm
  double sx = 0, sz = 0, angle = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    rmtrack::Pose q = rmtrack::perturb_pose(gt, p, rng);
    sx += std::pow(q.t_m.x() - gt.t_m.x(), 2);
    sz += std::pow(q.t_m.z() - gt.t_m.z(), 2);
    angle += std::acos(std::clamp(((q.R * gt.R.transpose()).trace() - 1) / 2, -1.0, 1.0));
  }
  EXPECT_NEAR(std::sqrt(sx / n), 0.01, 0.001);
  EXPECT_NEAR(std::sqrt(sz / n), 0.05, 0.004);
  // Three independent N(0, s) angles: the mean rotation angle is about sqrt(8 / pi) s = 1.596 s = 23.9 deg.
  EXPECT_NEAR(angle / n * 180 / 3.14159265358979, 1.596 * 15, 1.5);
}

// The symmetric target against a brute force over the symmetry group: continuous angles every 0.01 deg, each
// composed with every discrete symmetry (and the identity), scored by the rotation angle to the source.
TEST(RmtrackGeometry, ClosestSymmetricPoseIsTheBruteForceMinimumAndLooksTheSame) {
  constexpr double kPi = 3.14159265358979323846;
  auto angle_deg = [](const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
    return std::acos(std::clamp(((A.transpose() * B).trace() - 1) / 2, -1.0, 1.0)) * 180 / kPi;
  };
  Rng rng(11, "symmetry");
  rmtrack::Symmetries sym;
  sym.continuous.push_back({Eigen::Vector3d(0.2, -0.1, 1.0).normalized(), Eigen::Vector3d(0.004, -0.003, 0.01)});
  sym.discrete.push_back({Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitX()).toRotationMatrix(), {0, 0, 0.02}});
  const Eigen::Vector3d a = sym.continuous[0].axis, o = sym.continuous[0].offset_m;
  for (int trial = 0; trial < 20; ++trial) {
    rmtrack::Pose gt;
    gt.R = Eigen::Quaterniond(rng.normal(), rng.normal(), rng.normal(), rng.normal()).normalized().toRotationMatrix();
    gt.t_m = {rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.5, 1.0)};
    rmtrack::Perturbation p;
    p.rotation_deg = 40;
    const rmtrack::Pose source = rmtrack::perturb_pose(gt, p, rng);
    const rmtrack::Pose got = rmtrack::closest_symmetric_pose(gt, source, sym);

    double best = 1e9;
    std::vector<rmtrack::Pose> discrete{{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()}, sym.discrete[0]};
    for (const rmtrack::Pose& T : discrete)
      for (int k = 0; k < 36000; ++k) {
        const Eigen::Matrix3d Ra = Eigen::AngleAxisd(k * 0.01 * kPi / 180, a).toRotationMatrix();
        best = std::min(best, angle_deg(source.R, gt.R * T.R * Ra));
      }
    EXPECT_NEAR(angle_deg(source.R, got.R), best, 0.01) << "trial " << trial;
    EXPECT_LE(angle_deg(source.R, got.R), angle_deg(source.R, gt.R) + 1e-9);

    // got = gt composed with a symmetry: in the model frame, p -> S p + s_t is a discrete symmetry (or the
    // identity) after a rotation about the axis through o.
    const Eigen::Matrix3d S = gt.R.transpose() * got.R;
    const Eigen::Vector3d s_t = gt.R.transpose() * (got.t_m - gt.t_m);
    // So the axis's points land on the axis's image under one of the discrete transforms,
    bool on_image = false;
    for (const rmtrack::Pose& T : discrete) {
      const Eigen::Vector3d image_o = T.R * o + T.t_m, image_a = T.R * a;
      double off = 0;
      for (double l : {-0.05, 0.0, 0.07}) {
        const Eigen::Vector3d q = S * (o + l * a) + s_t - image_o;
        off = std::max(off, (q - q.dot(image_a) * image_a).norm());
      }
      // ... and the rotation part is the discrete one after a rotation about the axis.
      on_image = on_image || (off < 1e-9 && (T.R.transpose() * S * a - a).norm() < 1e-9);
    }
    EXPECT_TRUE(on_image) << "trial " << trial;
  }
  // No symmetries: the ground truth itself.
  rmtrack::Pose gt, source;
  gt.t_m = {0, 0, 1};
  source.R = Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const rmtrack::Pose same = rmtrack::closest_symmetric_pose(gt, source, rmtrack::Symmetries{});
  EXPECT_TRUE(same.R.isApprox(gt.R) && same.t_m.isApprox(gt.t_m));
}

}  // namespace
}  // namespace vkp::test
