// RANSAC rigid fit, point-to-plane ICP, pose graph and bundle adjustment on synthetic data with known answers.
#include <gtest/gtest.h>

#include <cmath>

#include "label/bundle_adjustment.h"
#include "label/icp.h"
#include "label/matching.h"
#include "label/pose_graph.h"
#include "runtime/random.h"

namespace vkp::label {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Isometry3d pose(const Eigen::Vector3d& axis_angle, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (axis_angle.norm() > 0)
    T.linear() = Eigen::AngleAxisd(axis_angle.norm(), axis_angle.normalized()).toRotationMatrix();
  T.translation() = t;
  return T;
}

Eigen::Isometry3d random_perturbation(Rng& rng, double sigma_m, double sigma_deg) {
  const double r = sigma_deg * kPi / 180;
  return pose({rng.normal() * r, rng.normal() * r, rng.normal() * r},
              {rng.normal() * sigma_m, rng.normal() * sigma_m, rng.normal() * sigma_m});
}

double error_mm(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.inverse() * b).translation().norm() * 1e3;
}
double error_deg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) { return rotation_angle_deg(a.inverse() * b); }

TEST(LabelRansac, RecoversKnownTransformWithOutliers) {
  Rng rng(3, "ransac");
  const Eigen::Isometry3d truth = pose({0.3, -0.2, 0.5}, {0.12, -0.05, 0.3});
  std::vector<Eigen::Vector3d> src, dst;
  int inliers = 0;
  for (int i = 0; i < 300; ++i) {
    const Eigen::Vector3d p(rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.5, 1.0));
    src.push_back(p);
    if (i % 5 < 2) {  // 40% outliers: random points anywhere
      dst.emplace_back(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.3, 1.3));
    } else {
      dst.push_back(truth * p + Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()) * 0.0005);
      ++inliers;
    }
  }
  const RigidFit fit = ransac_rigid(src, dst, {.iterations = 300, .inlier_distance_m = 0.005, .min_inliers = 20});
  ASSERT_TRUE(fit.ok);
  EXPECT_LT(error_mm(truth, fit.dst_from_src), 0.5);
  EXPECT_LT(error_deg(truth, fit.dst_from_src), 0.1);
  EXPECT_GE(int(fit.inliers.size()), inliers - 5);
  EXPECT_LE(int(fit.inliers.size()), inliers + 5);  // random outliers rarely land within 5 mm
  // A plain least-squares fit over everything is pulled off by the outliers: the test would notice a RANSAC that
  // did nothing.
  EXPECT_GT(error_mm(truth, fit_rigid(src, dst)), 5.0);
}

// Depth of a camera at world_from_camera looking at the height field z = 0.8 + 0.03 sin(9x) cos(7y) (+ a step)
// of the world frame, by fixed-point iteration along each ray.
data::ImageF32 height_field_depth(const Eigen::Isometry3d& world_from_camera, const Intrinsics& k, int w, int h) {
  auto surface_z = [](double x, double y) {
    return 0.8 + 0.03 * std::sin(9 * x) * std::cos(7 * y) + (x > 0.05 ? -0.04 : 0.0) + 0.1 * y;
  };
  data::ImageF32 depth(w, h, 1);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3d d = world_from_camera.linear() * Eigen::Vector3d((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1);
      const Eigen::Vector3d o = world_from_camera.translation();
      double s = 0.8;
      for (int it = 0; it < 40; ++it) {
        const Eigen::Vector3d p = o + s * d;
        s = (surface_z(p.x(), p.y()) - o.z()) / d.z();
      }
      depth.at(u, v) = float(s);
    }
  return depth;
}

TEST(LabelIcp, PointToPlaneConvergesFromPerturbedPose) {
  const Intrinsics k{300, 300, 159.5, 119.5};
  const Eigen::Isometry3d world_from_b = pose({0.02, -0.03, 0.04}, {0.03, -0.02, 0.01});
  const data::ImageF32 target = height_field_depth(Eigen::Isometry3d::Identity(), k, 320, 240);
  const data::ImageF32 source = height_field_depth(world_from_b, k, 320, 240);
  // 2 cm and 3 degrees off.
  const Eigen::Isometry3d initial = world_from_b * pose({0.03, 0.03, -0.03}, {0.015, -0.01, 0.008});
  ASSERT_GT(error_mm(world_from_b, initial), 15.0);
  const IcpResult r = icp_point_to_plane(source, target, k, initial);
  ASSERT_TRUE(r.ok);
  EXPECT_LT(error_mm(world_from_b, r.target_from_source), 0.5);
  EXPECT_LT(error_deg(world_from_b, r.target_from_source), 0.05);
  EXPECT_LT(r.rms_m, 0.0005);
  EXPECT_GT(r.overlap, 0.7);
}

// 60 poses around a circle of 1 m radius, back to the start.
std::vector<Eigen::Isometry3d> circle_trajectory(int n) {
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * kPi * i / n;
    poses.push_back(pose({0, a, 0.1 * std::sin(a)}, {std::sin(a), 0.05 * std::sin(3 * a), 1 - std::cos(a)}));
  }
  return poses;
}

double mean_error_mm(const std::vector<Eigen::Isometry3d>& truth, const std::vector<Eigen::Isometry3d>& estimate) {
  double sum = 0;
  for (size_t i = 0; i < truth.size(); ++i) sum += error_mm(truth[i], estimate[i]);
  return sum / double(truth.size());
}

TEST(LabelPoseGraph, LoopClosureReducesOdometryDrift) {
  const int n = 60;
  const std::vector<Eigen::Isometry3d> truth = circle_trajectory(n);
  Rng rng(5, "pose_graph");
  std::vector<PoseEdge> edges;
  for (int i = 1; i < n; ++i)
    edges.push_back({i - 1, i, truth[size_t(i - 1)].inverse() * truth[size_t(i)] * random_perturbation(rng, 0.003, 0.3),
                     false, 0.003, 0.3});
  const std::vector<Eigen::Isometry3d> odometry = chain_odometry(edges, n);
  for (int j : {0, 2, 4})
    edges.push_back({j, n - 1 - j,
                     truth[size_t(j)].inverse() * truth[size_t(n - 1 - j)] * random_perturbation(rng, 0.001, 0.1), true,
                     0.001, 0.1});
  std::vector<Eigen::Isometry3d> optimized = odometry;
  const PoseGraphReport report = optimize_pose_graph(optimized, edges);
  EXPECT_LT(report.final_cost, report.initial_cost);
  const double before = mean_error_mm(truth, odometry), after = mean_error_mm(truth, optimized);
  EXPECT_GT(before, 10.0);  // the drift is there to be removed
  // The loop closures pin the end to the start: the end's error goes, the middle's (a random walk from both
  // sides) shrinks less.
  EXPECT_LT(after, 0.7 * before) << "odometry " << before << " mm, pose graph " << after << " mm";
  EXPECT_LT(error_mm(truth[size_t(n - 1)], optimized[size_t(n - 1)]),
            0.2 * error_mm(truth[size_t(n - 1)], odometry[size_t(n - 1)]));

  // A wrong loop closure (20 cm off): the robust loss keeps it from bending the trajectory.
  edges.push_back({10, 40, truth[10].inverse() * truth[40] * pose({0, 0, 0.2}, {0.2, 0, 0}), true, 0.001, 0.1});
  std::vector<Eigen::Isometry3d> with_outlier = odometry;
  optimize_pose_graph(with_outlier, edges);
  EXPECT_LT(mean_error_mm(truth, with_outlier), after + 0.1 * after + 1.0);
  EXPECT_LT(error_mm(truth[0], optimized[0]), 1e-9);  // frame 0 held fixed
}

// ICP's information of a left perturbation, moved to the edge's right perturbation: d'^T I' d' = c d^T H d for
// T exp(d') = exp(d) T, with one scale c for every direction, and I' rescaled to the isotropic sigmas' determinant.
TEST(LabelPoseGraph, IcpInformationKeepsItsShapeInTheEdgeFrame) {
  Rng rng(3, "icp_information");
  Eigen::Matrix<double, 6, 6> M;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) M(r, c) = rng.normal();
  const Matrix6d H = M * M.transpose() * 1e8 + Matrix6d::Identity() * 1e6;
  const Eigen::Isometry3d T = pose({0.3, -0.5, 0.2}, {0.12, -0.05, 0.4});
  const double sigma_m = 0.0003, sigma_deg = 0.03;
  const Matrix6d I = edge_information_from_icp(H, T, sigma_m, sigma_deg);
  const double sigma_rad = sigma_deg * kPi / 180;
  EXPECT_NEAR(std::log(I.determinant()), -6 * std::log(sigma_rad) - 6 * std::log(sigma_m), 1e-6);
  std::vector<double> ratios;
  for (int trial = 0; trial < 6; ++trial) {
    Eigen::Matrix<double, 6, 1> d;
    for (int i = 0; i < 6; ++i) d[i] = rng.normal() * 1e-6;
    // exp(d) T to first order: rotate by w, then add v (as ICP's update).
    Eigen::Isometry3d left = Eigen::Isometry3d::Identity();
    left.linear() = pose(d.head<3>(), Eigen::Vector3d::Zero()).linear();
    left.translation() = d.tail<3>();
    const Eigen::Isometry3d relative = T.inverse() * (left * T);
    const Eigen::AngleAxisd aa(relative.linear());
    Eigen::Matrix<double, 6, 1> d_edge;
    d_edge << aa.angle() * aa.axis(), relative.translation();
    ratios.push_back(double(d_edge.transpose() * I * d_edge) / double(d.transpose() * H * d));
  }
  for (double r : ratios) EXPECT_NEAR(r / ratios[0], 1.0, 1e-4);
}

// Two measurements of the same edge, each precise in one direction only: the pose graph follows each along the
// direction it pins (whitening by the full information), where isotropic edges would average them.
TEST(LabelPoseGraph, AnisotropicEdgesPullAlongTheirPreciseDirections) {
  Matrix6d precise_x = Matrix6d::Identity() * 1e4, precise_y = precise_x;
  precise_x(3, 3) = 1e8;
  precise_y(4, 4) = 1e8;
  std::vector<PoseEdge> edges = {{0, 1, pose({0, 0, 0}, {0.01, 0, 0})}, {0, 1, pose({0, 0, 0}, {0, 0.02, 0})}};
  edges[0].information = precise_x;
  edges[1].information = precise_y;
  std::vector<Eigen::Isometry3d> poses(2, Eigen::Isometry3d::Identity());
  optimize_pose_graph(poses, edges);
  EXPECT_NEAR(poses[1].translation().x(), 0.01, 1e-5);
  EXPECT_NEAR(poses[1].translation().y(), 0.02, 1e-5);
  EXPECT_NEAR(poses[1].translation().z(), 0.0, 1e-6);
  for (PoseEdge& e : edges) e.information.reset();
  optimize_pose_graph(poses, edges);
  EXPECT_NEAR(poses[1].translation().x(), 0.005, 1e-5);
  EXPECT_NEAR(poses[1].translation().y(), 0.01, 1e-5);
}

TEST(LabelBundleAdjustment, ReducesReprojectionAndPoseError) {
  Rng rng(7, "bundle");
  BundleProblem problem;
  problem.k = {500, 500, 319.5, 239.5};
  std::vector<Eigen::Isometry3d> truth;
  for (int f = 0; f < 12; ++f) truth.push_back(pose({0.02 * f, -0.01 * f, 0.005 * f}, {0.03 * f, 0.01 * f, 0.0}));
  std::vector<Eigen::Vector3d> points;
  for (int j = 0; j < 300; ++j)
    points.emplace_back(rng.uniform(-0.4, 0.8), rng.uniform(-0.3, 0.4), rng.uniform(0.8, 1.5));
  for (int f = 0; f < 12; ++f)
    for (int j = 0; j < 300; ++j) {
      const Eigen::Vector3d p = truth[size_t(f)].inverse() * points[size_t(j)];
      const Eigen::Vector2d uv = problem.k.project(p);
      if (uv.x() < 0 || uv.y() < 0 || uv.x() > 639 || uv.y() > 479) continue;
      problem.observations.push_back(
          {f, j, uv + Eigen::Vector2d(rng.normal(), rng.normal()) * 0.3, p.z() * (1 + 0.001 * rng.normal())});
    }
  problem.world_from_frame = truth;
  for (size_t f = 1; f < truth.size(); ++f)
    problem.world_from_frame[f] = truth[f] * random_perturbation(rng, 0.004, 0.3);
  for (const Eigen::Vector3d& X : points)
    problem.points_world_m.push_back(X + Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()) * 0.003);
  const double pose_error_before = mean_error_mm(truth, problem.world_from_frame);
  const BundleReport r = bundle_adjust(problem);
  const double pose_error_after = mean_error_mm(truth, problem.world_from_frame);
  EXPECT_GT(r.rms_reprojection_before_px, 2.0);
  EXPECT_LT(r.rms_reprojection_after_px, 0.45);  // about the 0.3 px noise (two coordinates)
  EXPECT_LT(pose_error_after, 0.3 * pose_error_before)
      << "before " << pose_error_before << " mm, after " << pose_error_after << " mm";
}

}  // namespace
}  // namespace vkp::label
