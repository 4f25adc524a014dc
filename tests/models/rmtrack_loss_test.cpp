// RMTrack's point-matching loss: the Rodrigues rotation and the loss through the op harness against float64
// references that use std::sin / std::cos (not the series the graph evaluates), and the graph loss against the
// host's point_matching_error on real poses; the auxiliary flow loss and its target from real renderings.
#include "models/rmtrack_loss.h"

#include <gtest/gtest.h>

#include <cmath>

#include "models/rmtrack_flow_pose.h"
#include "op_harness.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/step.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// R(r) q in float64 by the closed form of Rodrigues' formula.
void rotate(const double* r, const double* q, double* out) {
  const double t = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  const double a = t > 1e-12 ? std::sin(t) / t : 1.0, b = t > 1e-12 ? (1.0 - std::cos(t)) / (t * t) : 0.5;
  const double cross[3] = {r[1] * q[2] - r[2] * q[1], r[2] * q[0] - r[0] * q[2], r[0] * q[1] - r[1] * q[0]};
  const double dot = r[0] * q[0] + r[1] * q[1] + r[2] * q[2], t2 = t * t;
  for (int i = 0; i < 3; ++i) out[i] = q[i] + a * cross[i] + b * (r[i] * dot - t2 * q[i]);
}

constexpr double kScale = 10.0;  // translation_output_scale

OpCase rotate_case(int64_t B, int64_t P, double max_component) {
  OpCase c;
  c.name = fmt::format("rotate_points_by_vector/{}x{}/r{}", B, P, max_component);
  c.input_shapes = {{B, 1, 3}, {B, P, 3}};
  c.build = [](Graph&, const std::vector<Tensor>& in) { return rotate_points_by_vector(in[0], in[1]); };
  c.reference = [B, P](const std::vector<Values>& in) {
    Values out(size_t(B * P * 3));
    for (int64_t b = 0; b < B; ++b)
      for (int64_t p = 0; p < P; ++p)
        rotate(&in[0][size_t(b * 3)], &in[1][size_t((b * P + p) * 3)], &out[size_t((b * P + p) * 3)]);
    return out;
  };
  c.adjust_input = [max_component](int input, std::vector<float>& v) {
    if (input == 0)
      for (float& x : v) x *= float(max_component);
  };
  return c;
}

OpCase point_matching_case(int64_t B, int64_t P) {
  OpCase c;
  c.name = fmt::format("point_matching_loss/{}x{}", B, P);
  // prediction, source points, source translation, source depth, target points
  c.input_shapes = {{B, 6}, {B, P, 3}, {B, 1, 3}, {B, 1, 1}, {B, P, 3}};
  c.build = [](Graph&, const std::vector<Tensor>& in) {
    return point_matching_loss(in[0], {in[1], in[2], in[3], in[4]}, kScale);
  };
  c.reference = [B, P](const std::vector<Values>& in) {
    double sum = 0;
    for (int64_t b = 0; b < B; ++b) {
      const double* pred = &in[0][size_t(b * 6)];
      for (int64_t p = 0; p < P; ++p) {
        double moved[3];
        rotate(pred, &in[1][size_t((b * P + p) * 3)], moved);
        for (int i = 0; i < 3; ++i) {
          const double x = moved[i] + in[2][size_t(b * 3 + i)] + in[3][size_t(b)] * pred[3 + i] / kScale;
          const double d = x - in[4][size_t((b * P + p) * 3 + i)];
          sum += d * d;
        }
      }
    }
    return Values{sum / double(B * P * 3)};
  };
  c.adjust_input = [](int input, std::vector<float>& v) {
    if (input == 3)
      for (float& x : v) x = 2.0f + 2.0f * x;  // depth / diameter: positive, as in front of the camera
  };
  return c;
}

// flow_loss(prediction, {target, weight}) = sum w (p - t)^2 / (sum w + 1e-6), w broadcast over x and y.
OpCase flow_loss_case(int64_t B, int64_t side) {
  OpCase c;
  c.name = fmt::format("flow_loss/{}x{}", B, side);
  c.input_shapes = {{B, 2, side, side}, {B, 2, side, side}, {B, 1, side, side}};
  c.build = [](Graph&, const std::vector<Tensor>& in) { return flow_loss(in[0], {in[1], in[2]}); };
  c.reference = [B, side](const std::vector<Values>& in) {
    const int64_t cells = side * side;
    double sum = 0, weights = 0;
    for (int64_t b = 0; b < B; ++b)
      for (int64_t k = 0; k < cells; ++k) {
        const double w = in[2][size_t(b * cells + k)];
        weights += w;
        for (int64_t a = 0; a < 2; ++a) {
          const size_t i = size_t((b * 2 + a) * cells + k);
          sum += w * (in[0][i] - in[1][i]) * (in[0][i] - in[1][i]);
        }
      }
    return Values{sum / (weights + 1e-6)};
  };
  c.adjust_input = [](int input, std::vector<float>& v) {
    if (input == 2)
      for (float& x : v) x = 0.5f + 0.5f * x;  // a share of object pixels: in [0, 1]
  };
  return c;
}

}  // namespace

VKPOSE_OP_CASES(rmtrack_loss) {
  // One cell: the loss is S w / (w + 1e-6), whose gradient to the weight is only the epsilon's, S 1e-6 / (w + 1e-6)^2,
  // a difference of two terms of size S / w that float32 cannot resolve; the 2x3 case checks the weight's gradient.
  OpCase one_cell = flow_loss_case(1, 1);
  one_cell.no_grad = {2};
  return {rotate_case(1, 1, 0.0), rotate_case(3, 7, 1.0), rotate_case(2, 5, 1.15),
          point_matching_case(1, 1), point_matching_case(3, 11), one_cell, flow_loss_case(2, 3)};
}

// The flow target against float64 on the host: the rendering's xyz read back, each object pixel's model point
// moved by the target pose and projected with the crop's K', minus the pixel, averaged per 8 x 8 patch. With the
// target at the source pose the flow must vanish: that checks the pixel-centre convention of the grid and of
// crop_intrinsics against the renderer's own, which the host formula alone would not.
TEST(RmtrackFlow, TargetIsTheRenderedPointsReprojectedAtTheTargetPose) {
  constexpr int S = 40, side = S / 8;  // 5 x 5 patches
  MeshLibrary lib;
  lib.add(make_box(60, 40, 30));
  rmtrack::Pose source;
  source.R = rmtrack::rotation_from_vector(Eigen::Vector3d(0.5, -0.3, 0.4));
  source.t_m = Eigen::Vector3d(0.03, -0.02, 0.5);
  Eigen::Matrix3d K;
  K << 300, 0, 81.3, 0, 310, 62.1, 0, 0, 1;
  const rmtrack::ViewFieldWindow w = rmtrack::view_field_crop(source.t_m, K, 0.078, 1.4);
  const std::array<double, 4> kc = rmtrack::crop_intrinsics(K, w, S);

  Graph g(device());
  MeshTensors meshes = lib.to_graph(g);
  Tensor ids = g.input("ids", {1}, DType::I32), poses = g.input("poses", {1, 3, 4}), k = g.input("k", {1, 4}),
         crops = g.input("crops", {1, 4});
  const RenderTensors r = render(meshes, ids, poses, k, crops, S, S);
  FlowInputs in{g.input("R", {1, 3, 3}), g.input("t", {1, 3, 1}), g.input("f", {1, 2, 1}), g.input("c", {1, 2, 1})};
  const FlowTarget target = flow_target(in, r.xyz, r.mask);
  for (Tensor t : {r.xyz, r.mask, target.flow, target.weight}) g.retain(t);
  CompiledStep step = g.compile();
  step.upload_int(ids, {0});
  std::vector<float> pose(12);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) pose[size_t(4 * i + j)] = float(source.R(i, j));
    pose[size_t(4 * i + 3)] = float(1e3 * source.t_m[i]);
  }
  step.upload(poses, pose);
  step.upload(k, std::vector<float>{float(K(0, 0)), float(K(1, 1)), float(K(0, 2)), float(K(1, 2))});
  step.upload(crops, std::vector<float>{float(w.x0), float(w.y0), float(w.width), float(w.height)});
  step.upload(in.focal, std::vector<float>{float(kc[0]), float(kc[1])});
  step.upload(in.centre, std::vector<float>{float(kc[2]), float(kc[3])});

  auto run = [&](const rmtrack::Pose& tgt) {
    std::vector<float> R(9), t(3);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R[size_t(3 * i + j)] = float(tgt.R(i, j));
      t[size_t(i)] = float(1e3 * tgt.t_m[i]);
    }
    step.upload(in.rotation, R);
    step.upload(in.translation, t);
    step.run();
  };
  // At the source pose itself: no flow anywhere (a twentieth of a pixel of float error at most).
  run(source);
  std::vector<float> weight = step.read(target.weight), flow = step.read(target.flow);
  double covered = 0;
  for (float v : weight) covered += v;
  ASSERT_GT(covered, 6.0);  // the box covers a good part of the 25 patches
  for (size_t i = 0; i < flow.size(); ++i)
    if (weight[i % size_t(side * side)] > 0) EXPECT_NEAR(flow[i] * kFlowScale, 0.0, 0.05) << "cell " << i;

  rmtrack::Pose tgt;
  tgt.R = rmtrack::rotation_from_vector(Eigen::Vector3d(0.08, 0.12, -0.1)) * source.R;
  tgt.t_m = source.t_m + Eigen::Vector3d(0.006, -0.004, 0.02);
  run(tgt);
  const std::vector<float> xyz = step.read(r.xyz), mask = step.read(r.mask);
  weight = step.read(target.weight);
  flow = step.read(target.flow);
  double largest = 0;
  for (int py = 0; py < side; ++py)
    for (int px = 0; px < side; ++px) {
      double sum[2] = {0, 0}, count = 0;
      for (int y = 8 * py; y < 8 * py + 8; ++y)
        for (int x = 8 * px; x < 8 * px + 8; ++x) {
          const size_t p = size_t(y * S + x);
          if (mask[p] == 0) continue;
          const Eigen::Vector3d X(xyz[p], xyz[size_t(S * S) + p], xyz[size_t(2 * S * S) + p]);
          const Eigen::Vector3d c = tgt.R * X + 1e3 * tgt.t_m;
          sum[0] += kc[0] * c.x() / c.z() + kc[2] - x;
          sum[1] += kc[1] * c.y() / c.z() + kc[3] - y;
          count += 1;
        }
      const size_t cell = size_t(py * side + px);
      EXPECT_NEAR(weight[cell], count / 64.0, 1e-6);
      for (int a = 0; a < 2; ++a) {
        const double expected = count > 0 ? sum[a] / count / kFlowScale : 0.0;
        largest = std::max(largest, std::abs(expected));
        EXPECT_NEAR(flow[size_t(a * side * side) + cell], expected, 2e-4) << "patch " << px << ", " << py;
      }
    }
  EXPECT_GT(largest * kFlowScale, 2.0);  // the motion moves some patch by pixels: the check is not of zeros
}

TEST(RmtrackLoss, GraphLossMatchesTheHostErrorOnRealPoses) {
  Rng rng(7, "pm");
  const int B = 3, P = 9;
  const double d = 0.12;  // diameter, m
  std::vector<Eigen::Vector3d> points;
  for (int p = 0; p < P; ++p) points.emplace_back(rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05));
  std::vector<float> pred, src_pts, src_t, src_z, tgt_pts;
  double expected = 0;
  for (int b = 0; b < B; ++b) {
    rmtrack::Pose src, gt;
    src.R = rmtrack::rotation_from_vector(Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
    src.t_m = Eigen::Vector3d(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.4, 0.8));
    gt.R = rmtrack::rotation_from_vector(Eigen::Vector3d(0.1, -0.2, 0.05)) * src.R;
    gt.t_m = src.t_m + Eigen::Vector3d(0.01, -0.02, 0.03);
    rmtrack::Label label;
    for (double& v : label) v = rng.uniform(-0.3, 0.3);
    for (int k = 0; k < 6; ++k) pred.push_back(float(k < 3 ? label[size_t(k)] : label[size_t(k)] * kScale));
    for (int a = 0; a < 3; ++a) src_t.push_back(float(src.t_m[a] / d));
    src_z.push_back(float(src.t_m.z() / d));
    for (const Eigen::Vector3d& p : points) {
      const Eigen::Vector3d q = src.R * p / d, x = (gt.R * p + gt.t_m) / d;
      for (int a = 0; a < 3; ++a) src_pts.push_back(float(q[a])), tgt_pts.push_back(float(x[a]));
    }
    expected += point_matching_error(src, label, gt, points, d) / B;
  }
  Graph g(device(), Graph::Mode::Eager);
  Tensor loss = point_matching_loss(g.constant("pred", {B, 6}, pred),
                                    {g.constant("src_pts", {B, P, 3}, src_pts), g.constant("src_t", {B, 1, 3}, src_t),
                                     g.constant("src_z", {B, 1, 1}, src_z), g.constant("tgt", {B, P, 3}, tgt_pts)},
                                    kScale);
  EXPECT_NEAR(g.read(loss)[0], expected, 1e-5 * (1 + expected));
  // A perfect prediction scores 0 on the host.
  rmtrack::Pose src, gt;
  src.R = Eigen::Matrix3d::Identity();
  src.t_m = Eigen::Vector3d(0, 0, 0.5);
  gt.R = rmtrack::rotation_from_vector(Eigen::Vector3d(0.2, 0.1, -0.3));
  gt.t_m = Eigen::Vector3d(0.02, 0.01, 0.55);
  EXPECT_NEAR(point_matching_error(src, rmtrack::relative_pose_label(src, gt), gt, points, d), 0.0, 1e-20);
}

// The predicted pose the render-and-compare term renders is the host's apply_pose_label, in millimetres.
TEST(RmtrackLoss, PredictedPoseIsTheHostsAppliedLabel) {
  Rng rng(5, "predicted_pose");
  const int B = 3;
  std::vector<float> pred, src;
  std::vector<rmtrack::Pose> want;
  for (int b = 0; b < B; ++b) {
    rmtrack::Pose s;
    s.R = rmtrack::rotation_from_vector(Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)));
    s.t_m = Eigen::Vector3d(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.4, 0.8));
    rmtrack::Label label;
    for (double& v : label) v = rng.uniform(-0.3, 0.3);
    for (int k = 0; k < 6; ++k) pred.push_back(float(k < 3 ? label[size_t(k)] : label[size_t(k)] * kScale));
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) src.push_back(float(s.R(r, c)));
      src.push_back(float(1e3 * s.t_m[r]));
    }
    want.push_back(rmtrack::apply_pose_label(s, label));
  }
  Graph g(device(), Graph::Mode::Eager);
  const std::vector<float> got =
      g.read(predicted_pose_mm(g.constant("pred", {B, 6}, pred), g.constant("src", {B, 3, 4}, src), kScale));
  ASSERT_EQ(got.size(), size_t(12 * B));
  for (int b = 0; b < B; ++b)
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[size_t(12 * b + 4 * r + c)], want[size_t(b)].R(r, c), 2e-5);
      EXPECT_NEAR(got[size_t(12 * b + 4 * r + 3)], 1e3 * want[size_t(b)].t_m[r], 2e-3);
    }
}

TEST(RmtrackLoss, NamesParseAndBadShapesAreNamed) {
  for (RmtrackLoss l : {RmtrackLoss::Label, RmtrackLoss::PointMatching, RmtrackLoss::Both})
    EXPECT_EQ(parse_rmtrack_loss(rmtrack_loss_name(l)), l);
  expect_error([] { parse_rmtrack_loss("l2"); }, {"unknown loss 'l2'"});
  Graph g(device(), Graph::Mode::Eager);
  Tensor r = g.constant("r", {2, 3}, std::vector<float>(6, 0.0f));
  Tensor q = g.constant("q", {2, 4, 3}, std::vector<float>(24, 0.0f));
  expect_error([&] { rotate_points_by_vector(r, q); }, {"rotate_points_by_vector", "[2, 3]"});
}

// The flow solver inverts the flow target: the exact per-patch flow of a rendering to a known target pose, fed to
// pose_from_flow, gives the target pose back (up to the patch means' approximation: the mean of projected points
// is not quite the projection of their mean), far closer than the source it starts from; a crop with too few
// object patches keeps the source and says so.
TEST(RmtrackFlow, PnpOnTheExactFlowRecoversTheTargetPose) {
  constexpr int S = 64;
  MeshLibrary lib;
  lib.add(make_bumpy_sphere(3, 45.0, 0.2, 11));  // asymmetric bumps: the rotation is observable
  rmtrack::Pose source;
  source.R = rmtrack::rotation_from_vector(Eigen::Vector3d(0.3, 1.1, -0.5));
  source.t_m = Eigen::Vector3d(-0.02, 0.015, 0.45);
  Eigen::Matrix3d K;
  K << 290, 0, 160.4, 0, 291, 119.7, 0, 0, 1;
  const rmtrack::ViewFieldWindow w = rmtrack::view_field_crop(source.t_m, K, 0.1, 1.4);
  const std::array<double, 4> kc = rmtrack::crop_intrinsics(K, w, S);
  rmtrack::Pose target;
  target.R = rmtrack::rotation_from_vector(Eigen::Vector3d(0.07, -0.1, 0.06)) * source.R;
  target.t_m = source.t_m + Eigen::Vector3d(0.004, -0.003, 0.01);

  Graph g(device(), Graph::Mode::Eager);
  MeshTensors meshes = lib.to_graph(g);
  std::vector<float> pose(12), R(9), t(3);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) pose[size_t(4 * i + j)] = float(source.R(i, j)), R[size_t(3 * i + j)] = float(target.R(i, j));
    pose[size_t(4 * i + 3)] = float(1e3 * source.t_m[i]);
    t[size_t(i)] = float(1e3 * target.t_m[i]);
  }
  const RenderTensors r = render(
      meshes, g.constant_int("ids", {1}, {0}),
      g.constant("poses", {1, 3, 4}, pose),
      g.constant("k", {1, 4}, std::vector<float>{float(K(0, 0)), float(K(1, 1)), float(K(0, 2)), float(K(1, 2))}),
      g.constant("crops", {1, 4}, std::vector<float>{float(w.x0), float(w.y0), float(w.width), float(w.height)}), S, S);
  const FlowTarget flow =
      flow_target({g.constant("R", {1, 3, 3}, R), g.constant("t", {1, 3, 1}, t),
                   g.constant("f", {1, 2, 1}, std::vector<float>{float(kc[0]), float(kc[1])}),
                   g.constant("c", {1, 2, 1}, std::vector<float>{float(kc[2]), float(kc[3])})},
                  r.xyz, r.mask);
  const std::vector<float> f = g.read(flow.flow), xyz = g.read(r.xyz), mask = g.read(r.mask);
  auto angle_deg = [](const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
    return rmtrack::rotation_vector(a * b.transpose()).norm() * 180.0 / 3.14159265358979323846;
  };
  const rmtrack::FlowPoseResult fit = rmtrack::pose_from_flow(source, kc, f, xyz, mask, S);
  ASSERT_TRUE(fit.solved);
  EXPECT_GT(fit.patches, 12);
  const double start_deg = angle_deg(source.R, target.R), start_mm = 1e3 * (source.t_m - target.t_m).norm();
  EXPECT_GT(start_deg, 7.0);
  EXPECT_GT(start_mm, 8.0);
  EXPECT_LT(angle_deg(fit.pose.R, target.R), 0.5);  // 0.05 deg here
  EXPECT_LT(1e3 * (fit.pose.t_m - target.t_m).norm(), 2.0);  // 0.54 mm here

  std::vector<float> one_patch(mask.size(), 0.0f);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) one_patch[size_t(y * S + x)] = 1.0f;
  const rmtrack::FlowPoseResult none = rmtrack::pose_from_flow(source, kc, f, xyz, one_patch, S);
  EXPECT_FALSE(none.solved);
  EXPECT_EQ(none.patches, 1);
  EXPECT_EQ(none.pose.t_m, source.t_m);

  // The solvers' poses: regression ignores the fit; flow-pnp takes it; flow takes its rotation and the direction
  // of its translation at the pose head's depth; an unsolved fit leaves the pose head's pose to all three.
  rmtrack::Pose regressed;
  regressed.R = Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  regressed.t_m = {0.01, 0.02, 0.9};
  using rmtrack::PoseSolver;
  EXPECT_EQ(rmtrack::solved_pose(PoseSolver::Regression, regressed, fit).t_m, regressed.t_m);
  EXPECT_EQ(rmtrack::solved_pose(PoseSolver::FlowPnp, regressed, fit).t_m, fit.pose.t_m);
  const rmtrack::Pose flow_pose = rmtrack::solved_pose(PoseSolver::Flow, regressed, fit);
  EXPECT_TRUE(flow_pose.R.isApprox(fit.pose.R));
  EXPECT_NEAR(flow_pose.t_m.z(), 0.9, 1e-12);
  EXPECT_LT((flow_pose.t_m.normalized() - fit.pose.t_m.normalized()).norm(), 1e-12);
  for (PoseSolver solver : {PoseSolver::Flow, PoseSolver::FlowPnp})
    EXPECT_EQ(rmtrack::solved_pose(solver, regressed, none).t_m, regressed.t_m);
  expect_error([&] { rmtrack::pose_from_flow(source, kc, f, xyz, mask, 60); }, {"crop side 60"});
}

}  // namespace vkp::test
