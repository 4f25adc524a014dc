// RMTrack's point-matching loss: the Rodrigues rotation and the loss through the op harness against float64
// references that use std::sin / std::cos (not the series the graph evaluates), and the graph loss against the
// host's point_matching_error on real poses.
#include "models/rmtrack_loss.h"

#include <gtest/gtest.h>

#include <cmath>

#include "op_harness.h"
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

}  // namespace

VKPOSE_OP_CASES(rmtrack_loss) {
  return {rotate_case(1, 1, 0.0), rotate_case(3, 7, 1.0), rotate_case(2, 5, 1.15),
          point_matching_case(1, 1), point_matching_case(3, 11)};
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

TEST(RmtrackLoss, NamesParseAndBadShapesAreNamed) {
  for (RmtrackLoss l : {RmtrackLoss::Label, RmtrackLoss::PointMatching, RmtrackLoss::Both})
    EXPECT_EQ(parse_rmtrack_loss(rmtrack_loss_name(l)), l);
  expect_error([] { parse_rmtrack_loss("l2"); }, {"unknown loss 'l2'"});
  Graph g(device(), Graph::Mode::Eager);
  Tensor r = g.constant("r", {2, 3}, std::vector<float>(6, 0.0f));
  Tensor q = g.constant("q", {2, 4, 3}, std::vector<float>(24, 0.0f));
  expect_error([&] { rotate_points_by_vector(r, q); }, {"rotate_points_by_vector", "[2, 3]"});
}

}  // namespace vkp::test
