// `vkpose eval` as a library (data/pose_eval.h): ground truth scored as results gives 100% and zero errors;
// perturbations whose errors can be worked out by hand give those numbers; missing and stray estimates are counted.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "data/bop.h"
#include "data/cambridge.h"
#include "data/event_camera.h"
#include "data/pose_eval.h"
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
    EXPECT_NEAR(s.report.all.rotation_deg.rms, std::sqrt(300.0 / 5.0), 1e-4);  // paper 001's RMSE
  }
  // A prediction further away in time than the tolerance is a miss.
  const auto strict =
      eval::evaluate_relocalization(eval::read_camera_poses(path("gt_e.txt"), "events"),
                                    eval::read_camera_poses(path("pred_e.txt"), "events"), "events", 1e-4);
  EXPECT_EQ(strict.missed, 5u);
}

}  // namespace
}  // namespace vkp
