// `vkpose eval` as a library (data/pose_eval.h): ground truth scored as results gives 100% and zero errors;
// perturbations whose errors can be worked out by hand give those numbers; missing and stray estimates are counted.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <fstream>

#include "data/bop.h"
#include "data/cambridge.h"
#include "data/event_camera.h"
#include "data/pose_eval.h"
#include "data/synth.h"
#include "data/synth_objects.h"
#include "test_support.h"

namespace vkp {
namespace {

constexpr int kBox = 2, kDrill = 6;  // the box is symmetric (three half turns), the drill is not

class EvalBopTest : public test::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    root_ = path("bop");
    // The plain box has vertices only at its 8 corners, which the hand-computed ADD below relies on.
    synth::write_models(root_, {synth::make_object(kBox, 0, false), synth::make_object(kDrill, 0)});
    info_ = bop::read_models_info(bop::models_info_path(root_));
    bop::Scene scene;
    K_ << 572.4114, 0, 325.2611, 0, 573.57043, 242.04899, 0, 0, 1;
    for (int im = 0; im < 4; ++im) {
      const Eigen::Matrix3d R1 = Eigen::AngleAxisd(0.3 * im, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
      const Eigen::Matrix3d R2 =
          Eigen::AngleAxisd(0.5 + 0.2 * im, Eigen::Vector3d(-1, 0, 2).normalized()).toRotationMatrix();
      scene.gt[im] = {{kBox, R1, Eigen::Vector3d(-0.1, 0.02 * im, 0.7)},
                      {kDrill, R2, Eigen::Vector3d(0.1, -0.01 * im, 0.8)}};
      bop::CameraInfo cam;
      cam.K = K_;
      scene.camera[im] = cam;
    }
    bop::write_scene(bop::scene_dir(root_, "test", 0), scene);
    gt_ = scene.gt;
  }
  std::vector<bop::PoseEstimate> ground_truth_as_results() const {
    std::vector<bop::PoseEstimate> r;
    for (const auto& [im, list] : gt_)
      for (const auto& g : list) r.push_back({0, im, g.obj_id, 1.0, g.R_m2c, g.t_m2c_m, -1});
    return r;
  }
  const metrics::ObjectReport& row(const eval::BopEvalSummary& s, int obj_id) {
    for (const auto& o : s.report.objects)
      if (o.obj_id == obj_id) return o;
    throw Error("no row");
  }
  std::string root_;
  bop::ModelsInfo info_;
  bop::SceneGt gt_;
  Eigen::Matrix3d K_;
};

TEST_F(EvalBopTest, GroundTruthAsResultsScoresEverything) {
  // Through the CSV, as `vkpose eval bop --results` reads it.
  bop::write_results_csv(path("gt.csv"), ground_truth_as_results());
  const auto s = eval::evaluate_bop(root_, "test", bop::read_results_csv(path("gt.csv")), {});
  EXPECT_EQ(s.instances, 8u);
  EXPECT_EQ(s.matched, 8u);
  EXPECT_EQ(s.missed, 0u);
  ASSERT_EQ(s.report.objects.size(), 2u);
  EXPECT_TRUE(row(s, kBox).symmetric) << "symmetric by its models_info entry";
  EXPECT_FALSE(row(s, kDrill).symmetric);
  for (const metrics::ObjectReport* r : {&s.report.objects[0], &s.report.objects[1], &s.report.mean, &s.report.all}) {
    SCOPED_TRACE(r->name);
    EXPECT_EQ(r->add_accuracy, 1.0);
    EXPECT_EQ(r->adds_accuracy, 1.0);
    EXPECT_EQ(r->add_s_accuracy, 1.0);
    EXPECT_EQ(r->proj2d_accuracy, 1.0);
    EXPECT_DOUBLE_EQ(r->auc_add_s, 1.0);
    EXPECT_EQ(r->accuracy_5cm5deg, 1.0);
    EXPECT_NEAR(r->translation_m.median, 0.0, 1e-9);
    EXPECT_NEAR(r->rotation_deg.mean, 0.0, 1e-3);
  }
  eval::write_bop_plots(path("report"), s);
  for (const char* f : {"accuracy_add_s.png", "histogram_translation.png", "histogram_rotation.png"})
    EXPECT_TRUE(std::filesystem::exists(path("report") + "/" + f)) << f;
}

TEST_F(EvalBopTest, PerturbedEstimatesGiveTheHandComputedNumbers) {
  const double d = info_.at(kDrill).diameter_m;
  ASSERT_LT(0.2 * d, 0.05) << "the larger shift stays within 5 cm";
  const Eigen::Vector3d half_box = info_.at(kBox).size_m / 2;
  std::vector<bop::PoseEstimate> r = ground_truth_as_results();
  for (auto& e : r) {
    if (e.obj_id == kDrill) e.t_m.x() += (e.im_id < 2 ? 0.05 : 0.2) * d;  // ADD = the shift: 2 of 4 below 0.1 d
    if (e.obj_id == kBox) e.R = e.R * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  }
  const auto s = eval::evaluate_bop(root_, "test", r, {});
  const auto& drill = row(s, kDrill);
  EXPECT_DOUBLE_EQ(drill.add_accuracy, 0.5);
  EXPECT_DOUBLE_EQ(drill.add_s_accuracy, 0.5);
  EXPECT_NEAR(drill.translation_m.median, 0.125 * d, 1e-12);
  EXPECT_NEAR(drill.translation_m.mean, 0.125 * d, 1e-12);
  EXPECT_NEAR(drill.add_m.mean, 0.125 * d, 1e-9);
  EXPECT_NEAR(drill.rotation_deg.median, 0.0, 1e-3);
  EXPECT_EQ(drill.accuracy_5cm5deg, 1.0);
  // The box turned half about its z axis: every vertex (+-x, +-y, +-z) moves by 2 sqrt(x^2 + y^2); ADD-S is 0.
  const auto& box = row(s, kBox);
  EXPECT_NEAR(box.add_m.median, 2 * std::hypot(half_box.x(), half_box.y()), 1e-6);
  EXPECT_EQ(box.add_accuracy, 0.0);
  EXPECT_EQ(box.adds_accuracy, 1.0);
  EXPECT_EQ(box.add_s_accuracy, 1.0);
  EXPECT_NEAR(box.rotation_deg.median, 180.0, 1e-4);
  EXPECT_EQ(box.accuracy_5cm5deg, 0.0);
  EXPECT_DOUBLE_EQ(s.report.mean.add_s_accuracy, 0.75);
  // With no symmetric list from models_info and none given, the box falls back to ADD.
  const auto plain = eval::evaluate_bop(root_, "test", r, {}, false);
  EXPECT_EQ(row(plain, kBox).add_s_accuracy, 0.0);
}

TEST_F(EvalBopTest, MissingAndStrayEstimatesAreCounted) {
  std::vector<bop::PoseEstimate> r = ground_truth_as_results();
  r.erase(std::remove_if(r.begin(), r.end(), [](const auto& e) { return e.obj_id == kDrill && e.im_id == 3; }),
          r.end());
  r.push_back({0, 1, 5, 1.0, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 1), -1});  // object 5 is not there
  bop::PoseEstimate worse = r[0];
  worse.score = 0.1;
  worse.t_m.x() += 1.0;
  r.push_back(worse);  // a second, lower-scored estimate of an instance already matched
  const auto s = eval::evaluate_bop(root_, "test", r, {});
  EXPECT_EQ(s.missed, 1u);
  EXPECT_EQ(s.unmatched_estimates, 2u);
  EXPECT_DOUBLE_EQ(row(s, kDrill).add_accuracy, 0.75);
  EXPECT_EQ(row(s, kBox).add_accuracy, 1.0);
  EXPECT_TRUE(std::isinf(row(s, kDrill).translation_m.mean));
  test::expect_error([&] { eval::evaluate_bop(root_, "val", r, {}); }, {"val", "--split"});
}

TEST_F(EvalBopTest, ResultsWithoutTheHeaderLineScoreTheSame) {
  bop::write_results_csv(path("with.csv"), ground_truth_as_results());
  std::ifstream in(path("with.csv"));
  std::string header, rest;
  std::getline(in, header);
  ASSERT_EQ(header, "scene_id,im_id,obj_id,score,R,t,time");
  std::getline(in, rest, '\0');
  std::ofstream(path("without.csv")) << rest;
  const auto with = eval::evaluate_bop(root_, "test", bop::read_results_csv(path("with.csv")), {});
  const auto without = eval::evaluate_bop(root_, "test", bop::read_results_csv(path("without.csv")), {});
  EXPECT_EQ(without.matched, 8u);
  EXPECT_EQ(with.report.json(), without.report.json());
}

// Hand-built datasets of one object (obj 1, a cube of 100 mm with its 8 corners as the PLY's vertices, diameter
// 300 mm in models_info, so ADD < 0.1 d means below 30 mm) whose instances sit at x mm along the camera's x axis,
// 1 m away; estimates that only move an instance shift every point by the same vector, so ADD is that shift.
class EvalMatchingTest : public test::TempDirTest {
 protected:
  struct Gt {
    double x_mm = 0;
    double turn_deg = 0;  // about the camera's z axis
    double visib_fract = 1.0;
  };
  static Eigen::Matrix3d turn(double deg) {
    return Eigen::AngleAxisd(deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  }
  static Eigen::Vector3d at(double x_mm) { return Eigen::Vector3d(x_mm, 0, 1000) * 1e-3; }
  void write_dataset(const std::vector<Gt>& instances, const std::string& vertices_ply = kCubePly) {
    root_ = path("bop");
    std::filesystem::create_directories(root_ + "/models");
    std::ofstream(bop::model_path(root_, 1)) << vertices_ply;
    bop::ModelInfo m;
    m.diameter_m = 0.3;
    m.min_m = Eigen::Vector3d::Constant(-0.05), m.size_m = Eigen::Vector3d::Constant(0.1);
    bop::write_models_info(bop::models_info_path(root_), {{1, m}});
    bop::Scene scene;
    bop::CameraInfo cam;
    cam.K << 572.4114, 0, 325.2611, 0, 573.57043, 242.04899, 0, 0, 1;
    scene.camera[0] = cam;
    for (const Gt& g : instances) {
      scene.gt[0].push_back({1, turn(g.turn_deg), at(g.x_mm)});
      bop::GtInfo info;
      info.px_count_visib = 100, info.visib_fract = g.visib_fract;
      scene.gt_info[0].push_back(info);
    }
    bop::write_scene(bop::scene_dir(root_, "test", 0), scene);
  }
  static bop::PoseEstimate estimate(double score, double x_mm, double turn_deg = 0) {
    return {0, 0, 1, score, turn(turn_deg), at(x_mm), -1};
  }
  eval::BopEvalSummary evaluate(const std::vector<bop::PoseEstimate>& r, double min_visib = 0) {
    return eval::evaluate_bop(root_, "test", r, {}, true, min_visib);
  }
  static constexpr const char* kCubePly =
      "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "-50 -50 -50\n50 -50 -50\n-50 50 -50\n50 50 -50\n-50 -50 50\n50 -50 50\n-50 50 50\n50 50 50\n";
  std::string root_;
};

// The case: A (higher score) is 50 and 60 mm from g1 and g2, above the 30 mm threshold; B is 10 mm from g1
// and 120 mm from g2. Per threshold (the toolkit), A takes nothing and B takes g1: recall 1/2. One fixed matching,
// by least error (A -> g1, B -> g2) or by nearest translation (the same here), would give 0/2.
TEST_F(EvalMatchingTest, EachThresholdMatchesOnItsOwn) {
  write_dataset({{0}, {110}});
  const auto s = evaluate({estimate(0.9, 50), estimate(0.5, -10)});
  ASSERT_EQ(s.report.objects.size(), 1u);
  const metrics::ObjectReport& r = s.report.objects[0];
  EXPECT_EQ(s.instances, 2u);
  EXPECT_EQ(r.frames, 2u);
  EXPECT_DOUBLE_EQ(r.add_accuracy, 0.5);
  EXPECT_DOUBLE_EQ(r.add_s_accuracy, 0.5);
  // ADD-S of a shift s along a cube edge of 100 mm: 4 corners at |s| and 4 at |100 - |s||, or |s| - 100 past it:
  // A: 50 to g1, (60 + 40) / 2 = 50 to g2; B: 10 to g1, (120 + 20) / 2 = 70 to g2. B takes g1 again.
  EXPECT_DOUBLE_EQ(r.adds_accuracy, 0.5);
  // 5cm5deg: A is 50 mm (not below 50) and 60 mm off, B 10 mm from g1.
  EXPECT_DOUBLE_EQ(r.accuracy_5cm5deg, 0.5);
  // The statistics use the fixed assignment: A -> g1 (50 mm), B -> g2 (120 mm).
  EXPECT_NEAR(r.translation_m.median, 0.085, 1e-12);
  EXPECT_NEAR(r.add_m.mean, 0.085, 1e-9);
  EXPECT_EQ(s.matched, 2u);
  EXPECT_EQ(s.unmatched_estimates, 0u);
}

// Three estimates for two instances: only the two best scores count. C (0.9) is far from both; A and B (0.8 each)
// sit exactly on g1 and g2, and of equal scores the one first in the file is kept (Python's sorted is stable).
TEST_F(EvalMatchingTest, EstimatesBeyondTheInstanceCountAreDroppedByScore) {
  write_dataset({{0}, {110}});
  const auto a_first = evaluate({estimate(0.9, 500), estimate(0.8, 0), estimate(0.8, 110)});
  EXPECT_DOUBLE_EQ(a_first.report.objects[0].add_accuracy, 0.5);
  EXPECT_EQ(a_first.unmatched_estimates, 1u);
  ASSERT_EQ(a_first.frames.size(), 2u);  // the instances in file order
  EXPECT_TRUE(a_first.frames[0].correct.add);
  EXPECT_FALSE(a_first.frames[1].correct.add);
  const auto b_first = evaluate({estimate(0.8, 110), estimate(0.9, 500), estimate(0.8, 0)});
  EXPECT_FALSE(b_first.frames[0].correct.add);
  EXPECT_TRUE(b_first.frames[1].correct.add);
  // With the lowest score, the perfect estimate of g2 is dropped whatever its place in the file.
  const auto low = evaluate({estimate(0.1, 110), estimate(0.9, 500), estimate(0.8, 0)});
  EXPECT_DOUBLE_EQ(low.report.objects[0].add_accuracy, 0.5);
  EXPECT_FALSE(low.frames[1].correct.add);
}

// g3 is 5% visible: with --min-visib 0.1 it is neither counted nor matchable, so D, sitting on it, takes nothing,
// and only two estimates are kept per image (two valid instances).
TEST_F(EvalMatchingTest, InvalidInstancesAreNeitherCountedNorMatched) {
  write_dataset({{0}, {110}, {250, 0, 0.05}});
  const std::vector<bop::PoseEstimate> r = {estimate(1.0, 250), estimate(0.5, 0)};
  const auto strict = evaluate(r, 0.1);
  EXPECT_EQ(strict.instances, 2u);
  EXPECT_EQ(strict.ignored_instances, 1u);
  EXPECT_EQ(strict.report.objects[0].frames, 2u);
  EXPECT_DOUBLE_EQ(strict.report.objects[0].add_accuracy, 0.5);
  EXPECT_DOUBLE_EQ(strict.report.all.add_accuracy, 0.5);
  // Every instance counts without a minimum: D takes g3.
  const auto all = evaluate(r);
  EXPECT_EQ(all.instances, 3u);
  EXPECT_NEAR(all.report.objects[0].add_accuracy, 2.0 / 3.0, 1e-15);
  // A third estimate is beyond the two valid instances' count: left out.
  EXPECT_EQ(evaluate({estimate(1.0, 250), estimate(0.5, 0), estimate(0.4, 110)}, 0.1).unmatched_estimates, 1u);
}

// 5cm5deg has two elements: an estimate takes an instance only if both its rotation and translation errors are
// below those of the best so far. E1 is (1 deg, 40 mm) from g1 and (3 deg, 10 mm) from g2: it keeps g1, found
// first, though g2 is nearer in translation; E2 is (2 deg, 10 mm) from g1 and (6 deg, 60 mm) from g2, so it
// finds g1 taken and nothing else below: 1/2 (taking the least translation error would give 2/2).
TEST_F(EvalMatchingTest, TwoElementErrorsMustBothBeLower) {
  write_dataset({{0, 0}, {50, 4}});
  const auto s = evaluate({estimate(0.9, 40, 1), estimate(0.8, -10, -2)});
  EXPECT_DOUBLE_EQ(s.report.objects[0].accuracy_5cm5deg, 0.5);
  EXPECT_TRUE(s.frames[0].correct.pose_5cm5deg);
  EXPECT_FALSE(s.frames[1].correct.pose_5cm5deg);
}

// ADD averages over every vertex the PLY stores. Here (100, 0, 0) mm is stored twice: turned by 60 degrees about
// the model's z axis, each vertex p moves by 2 |p| sin(30 deg) = |p|, so over the stored list ADD is
// (0 + 3 x 0.1 m) / 4 = 0.075 m, while over the 3 distinct points it would be 0.2 / 3 = 0.0667 m.
TEST_F(EvalMatchingTest, AddAveragesOverTheStoredVertexList) {
  write_dataset({{0}}, "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                       "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
                       "0 0 0\n100 0 0\n100 0 0\n0 100 0\n3 0 1 3\n3 0 2 3\n");
  const auto s = evaluate({estimate(1.0, 0, 60)});
  ASSERT_EQ(s.frames.size(), 1u);
  EXPECT_NEAR(s.frames[0].add_m, 0.075, 1e-9);
  EXPECT_NEAR(s.frames[0].rotation_deg, 60.0, 1e-9);
}

// `vkpose synth bop` with two instances of each object per image (some cut by the border or hidden), and
// estimates scattered around the thresholds (0.1 d, 5 px, 5 cm and 5 deg): eval bop's rates equal those of the
// toolkit's rules (eval_calc_errors.py, pose_matching.match_poses, with --min-visib 0.1) worked out again here from
// the files, with brute-force errors.
class EvalRoundTripTest : public test::TempDirTest {
 protected:
  struct Errors {
    double add = 0, adds = 0, proj = 0, re = 0, te = 0;
  };
  static Errors errors_by_hand(const std::vector<Eigen::Vector3d>& pts, const Eigen::Matrix3d& K,
                               const Eigen::Matrix3d& Rg, const Eigen::Vector3d& tg, const Eigen::Matrix3d& Re,
                               const Eigen::Vector3d& te) {
    Errors e;
    for (const Eigen::Vector3d& p : pts) {
      const Eigen::Vector3d g = Rg * p + tg, x = Re * p + te;
      e.add += (g - x).norm();
      double nearest = INFINITY;
      for (const Eigen::Vector3d& q : pts) nearest = std::min(nearest, (g - (Re * q + te)).norm());
      e.adds += nearest;
      const Eigen::Vector3d a = K * g, b = K * x;
      e.proj += std::hypot(a.x() / a.z() - b.x() / b.z(), a.y() / a.z() - b.y() / b.z());
    }
    e.add /= double(pts.size()), e.adds /= double(pts.size()), e.proj /= double(pts.size());
    e.re = std::acos(std::clamp(((Re * Rg.transpose()).trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
    e.te = (tg - te).norm();
    return e;
  }
  // match_poses: errors[estimate][instance] lists one or two elements; returns which instances were taken.
  static std::vector<bool> toolkit_match(const std::vector<std::vector<std::vector<double>>>& errors,
                                         const std::vector<double>& thresholds, size_t instances) {
    std::vector<bool> taken(instances, false);
    for (const auto& estimate : errors) {
      int best = -1;
      std::vector<double> best_error = thresholds;
      for (size_t g = 0; g < instances; ++g) {
        if (taken[g]) continue;
        bool all_lower = true;
        for (size_t k = 0; k < thresholds.size(); ++k)
          if (!(estimate[g][k] < best_error[k])) all_lower = false;
        if (all_lower) best = int(g), best_error = estimate[g];
      }
      if (best >= 0) taken[size_t(best)] = true;
    }
    return taken;
  }
  static Eigen::Vector3d random_unit(Rng& rng) {
    return Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()).normalized();
  }
};

TEST_F(EvalRoundTripTest, RatesEqualTheToolkitsRulesOnASynthDataset) {
  synth::BopSynthConfig c;
  c.seed = 21;
  c.width = 128, c.height = 96;
  c.obj_ids = {2, 6};  // the box (symmetric: ADD-S in ADD(-S)) and the drill
  c.splits = {"test"};
  c.images_per_scene = 5;
  c.objects_per_image = 2;
  c.instances_per_object = 2;
  c.z_min_mm = 350, c.z_max_mm = 600;
  const std::string root = path("bop");
  synth::generate_bop(root, c, test::device());
  const bop::ModelsInfo info = bop::read_models_info(bop::models_info_path(root));
  const bop::Scene scene = bop::read_scene(bop::scene_dir(root, "test", 0));
  // The PLY's vertices are the generator's mesh positions (floats, mm).
  std::map<int, std::vector<Eigen::Vector3d>> points;
  for (const synth::SynthObject& o : synth::make_objects(c.seed, c.surface_pattern, c.obj_ids))
    for (size_t v = 0; v < o.mesh.vertex_count(); ++v)
      points[o.obj_id].push_back(Eigen::Vector3d(o.mesh.positions[3 * v], o.mesh.positions[3 * v + 1],
                                                 o.mesh.positions[3 * v + 2]) *
                                 1e-3);

  // Estimates in mm, written with every digit, so the reader parses exactly these numbers.
  struct Est {
    int im_id, obj_id;
    double score;
    Eigen::Matrix3d R;
    Eigen::Vector3d t_mm;
  };
  std::vector<Est> ests;
  Rng rng(5, "noise");
  size_t traps = 0, truncated = 0;
  for (const auto& [im_id, gts] : scene.gt) {
    for (size_t g = 0; g < gts.size(); ++g) {
      const double d_mm = info.at(gts[g].obj_id).diameter_m * 1e3;
      truncated += scene.gt_info.at(im_id)[g].bbox_obj[0] < 0;
      for (int k = 0, n = 1 + (rng.uniform() < 0.5); k < n; ++k) {
        const Eigen::Matrix3d turn(Eigen::AngleAxisd(rng.uniform(0, 7) * M_PI / 180, random_unit(rng)));
        const Eigen::Vector3d shift = random_unit(rng) * rng.uniform(0.6, 1.4) * 0.1 * d_mm;
        ests.push_back({im_id, gts[g].obj_id, rng.uniform(0.1, 1.0), turn * gts[g].R_m2c,
                        gts[g].t_m2c_m * 1e3 + shift});
      }
    }
    // The trap of EvalMatchingTest.EachThresholdMatchesOnItsOwn on the drill's two instances, when both count and
    // stand apart: A (top score) 0.15 d from g1, away from g2; B 0.05 d from g1.
    std::vector<size_t> drills;
    for (size_t g = 0; g < gts.size(); ++g)
      if (gts[g].obj_id == 6 && scene.gt_info.at(im_id)[g].visib_fract >= 0.1) drills.push_back(g);
    if (drills.size() != 2) continue;
    const double d_mm = info.at(6).diameter_m * 1e3;
    const Eigen::Vector3d g1 = gts[drills[0]].t_m2c_m * 1e3, g2 = gts[drills[1]].t_m2c_m * 1e3;
    if ((g1 - g2).norm() < 0.5 * d_mm) continue;
    ests.push_back({im_id, 6, 2.0, gts[drills[0]].R_m2c, g1 + (g1 - g2).normalized() * 0.15 * d_mm});
    ests.push_back({im_id, 6, 1.5, gts[drills[0]].R_m2c, g1 + random_unit(rng) * 0.05 * d_mm});
    ++traps;
  }
  {
    std::ofstream csv(path("results.csv"));  // no header line
    for (const Est& e : ests)
      csv << fmt::format("0,{},{},{},{} {} {} {} {} {} {} {} {},{} {} {},-1\n", e.im_id, e.obj_id, e.score, e.R(0, 0),
                         e.R(0, 1), e.R(0, 2), e.R(1, 0), e.R(1, 1), e.R(1, 2), e.R(2, 0), e.R(2, 1), e.R(2, 2),
                         e.t_mm.x(), e.t_mm.y(), e.t_mm.z());
  }
  EXPECT_GT(truncated, 0u) << "some instance is cut by the image border";
  EXPECT_GT(traps, 0u);

  // The toolkit's rules, per (image, object).
  struct Tally {
    size_t valid = 0, add = 0, adds = 0, add_s = 0, proj = 0, rete = 0;
  };
  std::map<int, Tally> tally;
  size_t ignored = 0, fixed_differs = 0;
  std::vector<double> fixed_te;  // the translation errors of the fixed assignment, +inf for a missed instance
  for (const auto& [im_id, gts] : scene.gt) {
    const Eigen::Matrix3d& K = scene.camera.at(im_id).K;
    for (int obj_id : c.obj_ids) {
      std::vector<size_t> valid;
      for (size_t g = 0; g < gts.size(); ++g)
        if (gts[g].obj_id == obj_id) {
          if (scene.gt_info.at(im_id)[g].visib_fract >= 0.1)
            valid.push_back(g);
          else
            ++ignored;
        }
      if (valid.empty()) continue;
      std::vector<const Est*> mine;
      for (const Est& e : ests)
        if (e.im_id == im_id && e.obj_id == obj_id) mine.push_back(&e);
      std::stable_sort(mine.begin(), mine.end(), [](const Est* a, const Est* b) { return a->score > b->score; });
      if (mine.size() > valid.size()) mine.resize(valid.size());
      const double d = info.at(obj_id).diameter_m;
      const bool sym = info.at(obj_id).symmetric();
      std::vector<std::vector<std::vector<double>>> add, adds, add_s, proj, rete;
      std::vector<std::vector<Errors>> all;
      for (const Est* e : mine) {
        for (auto* m : {&add, &adds, &add_s, &proj, &rete}) m->emplace_back();
        all.emplace_back();
        for (size_t g : valid) {
          const Errors x = errors_by_hand(points.at(obj_id), K, gts[g].R_m2c, gts[g].t_m2c_m, e->R, e->t_mm * 1e-3);
          all.back().push_back(x);
          auto over_d = [&](double v) { return x.te < d ? v / d : INFINITY; };  // no overlap of the spheres: inf
          add.back().push_back({over_d(x.add)});
          adds.back().push_back({over_d(x.adds)});
          add_s.back().push_back({over_d(sym ? x.adds : x.add)});
          proj.back().push_back({x.proj});
          rete.back().push_back({x.re, x.te});
        }
      }
      Tally& t = tally[obj_id];
      t.valid += valid.size();
      const std::vector<bool> add_s_taken = toolkit_match(add_s, {0.1}, valid.size());
      for (bool b : toolkit_match(add, {0.1}, valid.size())) t.add += b;
      for (bool b : toolkit_match(adds, {0.1}, valid.size())) t.adds += b;
      for (bool b : add_s_taken) t.add_s += b;
      for (bool b : toolkit_match(proj, {5.0}, valid.size())) t.proj += b;
      for (bool b : toolkit_match(rete, {5.0, 0.05}, valid.size())) t.rete += b;
      // The fixed assignment: by score, each estimate to the free instance of least ADD(-S).
      std::vector<int> owner(valid.size(), -1);
      for (size_t e = 0; e < mine.size(); ++e) {
        int best = -1;
        for (size_t g = 0; g < valid.size(); ++g) {
          const double v = sym ? all[e][g].adds : all[e][g].add;
          if (owner[g] < 0 && (best < 0 || v < (sym ? all[e][size_t(best)].adds : all[e][size_t(best)].add)))
            best = int(g);
        }
        owner[size_t(best)] = int(e);
      }
      for (size_t g = 0; g < valid.size(); ++g) {
        fixed_te.push_back(owner[g] < 0 ? INFINITY : all[size_t(owner[g])][g].te);
        const bool fixed_ok = owner[g] >= 0 && add_s[size_t(owner[g])][g][0] < 0.1;
        fixed_differs += fixed_ok != add_s_taken[g];
      }
    }
  }
  EXPECT_GE(fixed_differs, traps) << "the traps make the toolkit's matching differ from the fixed assignment";

  const auto s = eval::evaluate_bop(root, "test", bop::read_results_csv(path("results.csv")), {}, true, 0.1);
  size_t valid = 0;
  for (const auto& [obj_id, t] : tally) valid += t.valid;
  EXPECT_EQ(s.instances, valid);
  EXPECT_EQ(s.ignored_instances, ignored);
  ASSERT_EQ(s.report.objects.size(), tally.size());
  Tally pooled;
  for (const metrics::ObjectReport& r : s.report.objects) {
    SCOPED_TRACE(r.name);
    const Tally& t = tally.at(r.obj_id);
    EXPECT_EQ(r.frames, t.valid);
    EXPECT_DOUBLE_EQ(r.add_accuracy, double(t.add) / double(t.valid));
    EXPECT_DOUBLE_EQ(r.adds_accuracy, double(t.adds) / double(t.valid));
    EXPECT_DOUBLE_EQ(r.add_s_accuracy, double(t.add_s) / double(t.valid));
    EXPECT_DOUBLE_EQ(r.proj2d_accuracy, double(t.proj) / double(t.valid));
    EXPECT_DOUBLE_EQ(r.accuracy_5cm5deg, double(t.rete) / double(t.valid));
    pooled.valid += t.valid, pooled.add += t.add, pooled.add_s += t.add_s, pooled.rete += t.rete;
  }
  EXPECT_DOUBLE_EQ(s.report.all.add_accuracy, double(pooled.add) / double(pooled.valid));
  EXPECT_DOUBLE_EQ(s.report.all.add_s_accuracy, double(pooled.add_s) / double(pooled.valid));
  EXPECT_DOUBLE_EQ(s.report.all.accuracy_5cm5deg, double(pooled.rete) / double(pooled.valid));
  std::sort(fixed_te.begin(), fixed_te.end());
  const size_t n = fixed_te.size();
  const double median = n % 2 ? fixed_te[n / 2] : 0.5 * (fixed_te[n / 2 - 1] + fixed_te[n / 2]);
  if (std::isfinite(median))
    EXPECT_NEAR(s.report.all.translation_m.median, median, 1e-12);
  else
    EXPECT_EQ(s.report.all.translation_m.median, median);
  fmt::print("round trip: {} valid instances ({} ignored), {} estimates, {} trap(s), {} ADD(-S) verdicts where the "
             "fixed assignment differs\n",
             valid, ignored, ests.size(), traps, fixed_differs);
}

class EvalRelocalizationTest : public test::TempDirTest {};

TEST_F(EvalRelocalizationTest, CambridgeAndEventsGiveTheHandComputedErrors) {
  std::vector<cambridge::Frame> gt, pred;
  std::vector<event_camera::StampedPose> gt_e, pred_e;
  for (int i = 0; i < 5; ++i) {
    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.2 * i, Eigen::Vector3d(0, 1, 1).normalized()));
    const Eigen::Vector3d p(i, 2.0 * i, 0.5);
    gt.push_back({fmt::format("seq1/frame{:05d}.png", i + 1), p, q});
    gt_e.push_back({0.01 * i, p, q});
    // 0.5 m off (a 3-4-5 triangle); frames 2..4 also turned by 10 degrees: rotation errors {0, 0, 10, 10, 10}.
    const Eigen::Quaterniond turn(Eigen::AngleAxisd(i >= 2 ? 10 * M_PI / 180 : 0.0, Eigen::Vector3d::UnitX()));
    const Eigen::Quaterniond qp = i == 4 ? Eigen::Quaterniond(-(q * turn).coeffs()) : q * turn;  // -q is q
    pred.push_back({gt.back().image, p + Eigen::Vector3d(0.3, 0.4, 0), qp});
    pred_e.push_back({0.01 * i + 2e-4, p + Eigen::Vector3d(0.3, 0.4, 0), qp});
  }
  cambridge::write_frames(path("gt.txt"), gt);
  cambridge::write_frames(path("pred.txt"), pred);
  event_camera::write_groundtruth(path("gt_e.txt"), gt_e);
  event_camera::write_groundtruth(path("pred_e.txt"), pred_e);
  for (const std::string format : {"cambridge", "events"}) {
    SCOPED_TRACE(format);
    const std::string suffix = format == "events" ? "_e" : "";
    const auto s =
        eval::evaluate_relocalization(eval::read_camera_poses(path("gt" + suffix + ".txt"), format),
                                      eval::read_camera_poses(path("pred" + suffix + ".txt"), format), format);
    EXPECT_EQ(s.matched, 5u);
    EXPECT_NEAR(s.report.all.translation_m.median, 0.5, 1e-6);
    EXPECT_NEAR(s.report.all.translation_m.mean, 0.5, 1e-6);
    EXPECT_NEAR(s.report.all.rotation_deg.median, 10.0, 1e-4);
    EXPECT_NEAR(s.report.all.rotation_deg.mean, 6.0, 1e-4);
    EXPECT_NEAR(s.report.all.translation_m.rms, 0.5, 1e-6);
    EXPECT_NEAR(s.report.all.rotation_deg.rms, std::sqrt(300.0 / 5.0), 1e-4);  // the camera-pose CNN paper's RMSE
  }
  // A prediction further away in time than the tolerance is a miss.
  const auto strict =
      eval::evaluate_relocalization(eval::read_camera_poses(path("gt_e.txt"), "events"),
                                    eval::read_camera_poses(path("pred_e.txt"), "events"), "events", 1e-4);
  EXPECT_EQ(strict.missed, 5u);
}

}  // namespace
}  // namespace vkp
