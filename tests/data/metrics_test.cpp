// Pose metrics: ground truth scored against itself gives 100%; hand-computed cases for every metric; ADD-S
// through the k-d tree against a brute-force O(N^2) reference; a symmetric object rotated about its axis; the
// report's table and JSON.
#include "data/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "runtime/random.h"
#include "test_support.h"

namespace vkp {
namespace {

using metrics::Points;
using metrics::Pose;

constexpr double kPi = 3.14159265358979323846;

Eigen::Matrix3d rot(double angle_deg, const Eigen::Vector3d& axis) {
  return Eigen::AngleAxisd(angle_deg * kPi / 180, axis.normalized()).toRotationMatrix();
}

Points random_points(size_t n, uint64_t seed, double half_extent_m) {
  Rng rng(seed, "points");
  Points p(n);
  for (auto& v : p) v = Eigen::Vector3d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)) * half_extent_m;
  return p;
}

// Points on `rings` circles of `per_ring` points around the z axis: a cylinder of radius r.
Points cylinder(double r, double height, int rings, int per_ring) {
  Points p;
  for (int k = 0; k < rings; ++k)
    for (int i = 0; i < per_ring; ++i) {
      const double a = 2 * kPi * i / per_ring;
      p.emplace_back(r * std::cos(a), r * std::sin(a), height * (double(k) / (rings - 1) - 0.5));
    }
  return p;
}

// The definition, nearest neighbour by brute force.
double adds_reference(const Points& pts, const Pose& gt, const Pose& est) {
  double sum = 0;
  for (const auto& p : pts) {
    double best = 1e300;
    for (const auto& q : pts) best = std::min(best, ((gt.R * p + gt.t_m) - (est.R * q + est.t_m)).norm());
    sum += best;
  }
  return sum / double(pts.size());
}

TEST(Metrics, HandComputedAddAndProj2d) {
  const Points pts = {{0.1, 0, 0}, {-0.1, 0, 0}};
  const Pose gt{Eigen::Matrix3d::Identity(), {0, 0, 1}};
  Pose est = gt;
  est.t_m.x() += 0.01;
  EXPECT_NEAR(metrics::add_m(pts, gt, est), 0.01, 1e-15);
  // 90 degrees about z: both points move by sqrt(2) * 0.1.
  est = gt;
  est.R = rot(90, Eigen::Vector3d::UnitZ());
  EXPECT_NEAR(metrics::add_m(pts, gt, est), std::sqrt(2.0) * 0.1, 1e-15);
  // ...but the set maps onto itself at 180 degrees: ADD 0.2, ADD-S 0.
  est.R = rot(180, Eigen::Vector3d::UnitZ());
  EXPECT_NEAR(metrics::add_m(pts, gt, est), 0.2, 1e-15);
  EXPECT_NEAR(metrics::ModelPoints(pts).adds_m(gt, est), 0.0, 1e-15);

  // Proj2D: f = 500 px, shift x by 8 mm at z = 1 m -> 4 px for every point.
  Eigen::Matrix3d K;
  K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  est = gt;
  est.t_m.x() += 0.008;
  EXPECT_NEAR(metrics::proj2d_px(pts, K, gt, est), 4.0, 1e-12);
  // Depth change 1 m -> 2 m: the points at x = +-0.1 project 50 px and 25 px from the centre: 25 px each.
  est = gt;
  est.t_m.z() = 2;
  EXPECT_NEAR(metrics::proj2d_px(pts, K, gt, est), 25.0, 1e-12);
  est.t_m.z() = -1;
  EXPECT_TRUE(std::isinf(metrics::proj2d_px(pts, K, gt, est)));
}

TEST(Metrics, AddsMatchesBruteForceAndTheCircleChord) {
  const Points pts = random_points(300, 3, 0.05);
  const metrics::ModelPoints model(pts);
  Rng rng(5, "poses");
  for (int trial = 0; trial < 5; ++trial) {
    const Pose gt{rot(rng.uniform(0, 180), {rng.uniform(-1, 1), rng.uniform(-1, 1), 1}), {0.01, -0.02, 0.7}};
    const Pose est{rot(rng.uniform(0, 30), {1, rng.uniform(-1, 1), 0.3}) * gt.R,
                   gt.t_m + Eigen::Vector3d(rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), 0.03)};
    EXPECT_NEAR(model.adds_m(gt, est), adds_reference(pts, gt, est), 1e-12) << "trial " << trial;
    EXPECT_LE(model.adds_m(gt, est), metrics::add_m(pts, gt, est) + 1e-15);
  }
  // N points on a circle of radius r rotated by half their spacing: every nearest neighbour is 2 r sin(pi / 2N).
  const int N = 36;
  const double r = 0.05;
  const Points ring = cylinder(r, 0, 2, N);
  const Pose gt{Eigen::Matrix3d::Identity(), {0, 0, 1}};
  const Pose est{rot(180.0 / N, Eigen::Vector3d::UnitZ()), {0, 0, 1}};
  EXPECT_NEAR(metrics::ModelPoints(ring).adds_m(gt, est), 2 * r * std::sin(kPi / (2 * N)), 1e-12);
  EXPECT_NEAR(metrics::add_m(ring, gt, est), 2 * r * std::sin(kPi / (2 * N)), 1e-12);  // same for ADD here
}

TEST(Metrics, SymmetricObjectRotatedAboutItsAxisScoresZeroAddsButLargeAdd) {
  const Points can = cylinder(0.04, 0.1, 11, 360);  // 1 degree spacing
  const Pose gt{rot(30, {1, 1, 0}), {0.05, -0.03, 0.8}};
  const Pose est{gt.R * rot(73.4, Eigen::Vector3d::UnitZ()), gt.t_m};  // spun about the model's own axis
  const double adds = metrics::ModelPoints(can).adds_m(gt, est), add = metrics::add_m(can, gt, est);
  EXPECT_LT(adds, 2 * 0.04 * std::sin(kPi / 720) + 1e-12);         // at most half a point spacing on the circle
  EXPECT_NEAR(add, 2 * 0.04 * std::sin(73.4 * kPi / 360), 1e-12);  // every point moves by the chord of 73.4 deg
  EXPECT_GT(add, 0.04);

  // Through the evaluator: with a diameter of 0.108 m, ADD fails the 0.1 d test, ADD-S passes, and ADD(-S)
  // follows the configured symmetric list.
  metrics::EvalConfig config;
  config.symmetric_obj_ids = {1};
  metrics::PoseEvaluator eval({{1, "can", 0.108, can}, {2, "same_can_not_listed", 0.108, can}}, config);
  eval.add(1, gt, est);
  eval.add(2, gt, est);
  const metrics::PoseReport r = eval.report();
  ASSERT_EQ(r.objects.size(), 2u);
  EXPECT_EQ(r.objects[0].add_accuracy, 0.0);
  EXPECT_EQ(r.objects[0].adds_accuracy, 1.0);
  EXPECT_EQ(r.objects[0].add_s_accuracy, 1.0);
  EXPECT_TRUE(r.objects[0].symmetric);
  EXPECT_EQ(r.objects[1].add_s_accuracy, 0.0);
  EXPECT_FALSE(r.objects[1].symmetric);
  EXPECT_NEAR(r.objects[0].rotation_deg.median, 73.4, 1e-9);
}

TEST(Metrics, HandComputedErrorsAucAndStats) {
  EXPECT_NEAR(metrics::rotation_error_deg(Eigen::Matrix3d::Identity(), rot(30, {1, 2, 3})), 30.0, 1e-9);
  EXPECT_NEAR(metrics::rotation_error_deg(rot(10, {0, 0, 1}), rot(-20, {0, 0, 1})), 30.0, 1e-9);
  const Eigen::Quaterniond q(rot(40, {0, 1, 1}));
  const Eigen::Quaterniond minus_q(-q.w(), -q.x(), -q.y(), -q.z());
  EXPECT_NEAR(metrics::rotation_error_deg(q, minus_q), 0.0, 1e-6);  // q and -q: the same rotation
  EXPECT_NEAR(metrics::rotation_error_deg(Eigen::Quaterniond::Identity(), q), 40.0, 1e-9);
  const Eigen::Quaterniond unnormalised(3 * q.w(), 3 * q.x(), 3 * q.y(), 3 * q.z());
  EXPECT_NEAR(metrics::rotation_error_deg(Eigen::Quaterniond::Identity(), unnormalised), 40.0, 1e-9);
  EXPECT_NEAR(metrics::translation_error_m({1, 2, 3}, {1, 5, 7}), 5.0, 1e-15);

  // PoseCNN's VOCap by hand: errors 2 cm and 5 cm -> (0.02 * 1/2 + 0.03 * 1 + 0.05 * 1) / 0.1 = 0.9.
  EXPECT_NEAR(metrics::auc_posecnn({0.02, 0.05}), 0.9, 1e-12);
  // A miss beyond 10 cm keeps the curve at 1/2: (0.02 * 1/2 + 0.08 * 1/2) / 0.1 = 0.5.
  EXPECT_NEAR(metrics::auc_posecnn({0.02, 0.2}), 0.5, 1e-12);
  EXPECT_NEAR(metrics::auc_posecnn({0.0, 0.0, 0.0}), 1.0, 1e-15);
  EXPECT_NEAR(metrics::auc_posecnn({std::numeric_limits<double>::infinity()}), 0.0, 1e-15);

  EXPECT_DOUBLE_EQ(metrics::accuracy_below({0.1, 0.2, 0.3, 0.4}, 0.3), 0.5);  // strictly below
  const metrics::ErrorStats s = metrics::error_stats({10, 1, 3, 2});
  EXPECT_DOUBLE_EQ(s.median, 2.5);
  EXPECT_DOUBLE_EQ(s.mean, 4.0);
  EXPECT_DOUBLE_EQ(s.rms, std::sqrt((100.0 + 1.0 + 9.0 + 4.0) / 4.0));
  EXPECT_DOUBLE_EQ(metrics::error_stats({5, 1, 3}).median, 3.0);
  EXPECT_TRUE(std::isnan(metrics::error_stats({}).median));
}

TEST(Metrics, EvaluatorThresholdsByHand) {
  // Diameter 0.1 m: ADD below 1 cm is correct. Points at +-5 cm along x; translation offsets give ADD exactly.
  const Points pts = {{0.05, 0, 0}, {-0.05, 0, 0}};
  Eigen::Matrix3d K;
  K << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  metrics::PoseEvaluator eval({{4, "box", 0.1, pts}}, {});
  const Pose gt{Eigen::Matrix3d::Identity(), {0, 0, 1}};
  auto shifted = [&](double dx, double rot_deg) {
    return Pose{rot(rot_deg, {0, 1, 0}), gt.t_m + Eigen::Vector3d(dx, 0, 0)};
  };
  eval.add(4, gt, shifted(0.009, 0), K);   // ADD 9 mm, 4.5 px, 5cm5deg yes
  eval.add(4, gt, shifted(0.011, 0), K);   // ADD 11 mm, 5.5 px
  eval.add(4, gt, shifted(0.04, 4.9), K);  // 4 cm and 4.9 deg: 5cm5deg yes, ADD no
  eval.add(4, gt, shifted(0.0, 5.1), K);   // 5.1 deg: 5cm5deg no
  eval.add_missed(4);
  const metrics::PoseReport r = eval.report();
  ASSERT_EQ(r.objects.size(), 1u);
  const metrics::ObjectReport& o = r.objects[0];
  EXPECT_EQ(o.frames, 5u);
  EXPECT_NEAR(eval.frames()[0].add_m, 0.009, 1e-15);
  EXPECT_NEAR(eval.frames()[0].proj2d_px, 4.5, 1e-12);
  EXPECT_NEAR(eval.frames()[3].rotation_deg, 5.1, 1e-9);
  // ADD < 1 cm: frame 0 only, and frame 3 (rotating +-5 cm by 5.1 deg about y moves each point 4.45 mm).
  EXPECT_NEAR(eval.frames()[3].add_m, 2 * 0.05 * std::sin(5.1 * kPi / 360), 1e-12);
  EXPECT_DOUBLE_EQ(o.add_accuracy, 2.0 / 5);
  EXPECT_DOUBLE_EQ(o.add_s_accuracy, 2.0 / 5);  // not in the symmetric list: ADD
  EXPECT_DOUBLE_EQ(o.accuracy_5cm5deg, 3.0 / 5);
  // Proj2D < 5 px: frame 0 (4.5 px) and frame 3 (rotation about y moves x by 5 cm * (1 - cos) and z by 5 cm sin).
  EXPECT_DOUBLE_EQ(o.proj2d_accuracy, 2.0 / 5);
  EXPECT_TRUE(std::isinf(o.translation_m.mean));      // the missed frame
  EXPECT_NEAR(o.translation_m.median, 0.011, 1e-15);  // of 0, 0.009, 0.011, 0.04, inf
  test::expect_error([&] { eval.add(99, gt, gt); }, {"no model for object 99"});
}

TEST(Metrics, GroundTruthAgainstItselfScoresOneHundredPercent) {
  std::vector<metrics::ObjectModel> models = {{1, "ape", 0.102, random_points(200, 1, 0.03)},
                                              {13, "bowl", 0.17, cylinder(0.08, 0.05, 5, 40)},
                                              {21, "", 0.09, random_points(100, 2, 0.04)}};
  metrics::EvalConfig config;
  config.symmetric_obj_ids = metrics::ycbv_symmetric_ids_posecnn();
  metrics::PoseEvaluator eval(models, config);
  Eigen::Matrix3d K;
  K << 1066.778, 0, 312.9869, 0, 1067.487, 241.3109, 0, 0, 1;
  Rng rng(11, "gt");
  for (int i = 0; i < 30; ++i) {
    const Pose gt{rot(rng.uniform(0, 180), {rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)}),
                  {rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.5, 1.5)}};
    eval.add(std::array{1, 13, 21}[i % 3], gt, gt, K);
  }
  const metrics::PoseReport r = eval.report();
  ASSERT_EQ(r.objects.size(), 3u);
  EXPECT_EQ(r.objects[2].name, "obj_000021");
  EXPECT_TRUE(r.objects[2].symmetric);
  for (const metrics::ObjectReport* o : {&r.objects[0], &r.objects[1], &r.objects[2], &r.mean, &r.all}) {
    SCOPED_TRACE(o->name);
    for (double rate : {o->add_accuracy, o->adds_accuracy, o->add_s_accuracy, o->proj2d_accuracy, o->auc_add,
                        o->auc_adds, o->auc_add_s, o->accuracy_5cm5deg})
      EXPECT_NEAR(rate, 1.0, 1e-12);
    EXPECT_NEAR(o->translation_m.median, 0, 1e-15);
    EXPECT_NEAR(o->rotation_deg.mean, 0, 1e-5);  // acos near 1 resolves ~1e-6 degrees
  }
  EXPECT_EQ(r.all.frames, 30u);

  const std::string table = r.table();
  EXPECT_NE(table.find("ADD(-S)<0.1d"), std::string::npos) << table;
  EXPECT_NE(table.find("bowl (s)"), std::string::npos) << table;
  EXPECT_NE(table.find("100.0"), std::string::npos) << table;
  EXPECT_NE(table.find("2*acos(|<q,q^>|)"), std::string::npos) << table;
  const nlohmann::json j = nlohmann::json::parse(r.json());
  EXPECT_EQ(j["objects"].size(), 3u);
  EXPECT_EQ(j["objects"][1]["name"], "bowl");
  EXPECT_NEAR(j["all"]["auc_add_s"].get<double>(), 1.0, 1e-12);
  EXPECT_EQ(j["config"]["symmetric_obj_ids"].size(), 5u);
}

TEST(Metrics, CameraRelocalisationReportHasOnlyPoseErrors) {
  // No model points (Event Camera Dataset, Cambridge): ADD-family columns are left out.
  metrics::PoseEvaluator eval({{0, "shapes_6dof", 0, {}}}, {});
  const Pose gt{Eigen::Matrix3d::Identity(), {1, 2, 3}};
  eval.add(0, gt, {rot(2, {0, 0, 1}), {1, 2, 3.02}});
  eval.add(0, gt, {rot(4, {0, 0, 1}), {1, 2, 3.06}});
  const metrics::PoseReport r = eval.report();
  EXPECT_NEAR(r.objects[0].translation_m.median, 0.04, 1e-12);
  EXPECT_NEAR(r.objects[0].rotation_deg.mean, 3.0, 1e-9);
  EXPECT_TRUE(std::isnan(r.objects[0].add_accuracy));
  EXPECT_DOUBLE_EQ(r.objects[0].accuracy_5cm5deg, 0.5);
  const std::string table = r.table();
  EXPECT_EQ(table.find("ADD"), std::string::npos) << table;
  EXPECT_NE(table.find("t med (m)"), std::string::npos) << table;
  EXPECT_TRUE(nlohmann::json::parse(r.json())["objects"][0]["add_accuracy"].is_null());
}

}  // namespace
}  // namespace vkp
