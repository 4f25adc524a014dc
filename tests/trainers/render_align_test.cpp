// Render-and-compare alignment by optical flow (trainers/tracking/render_align.h): a frame made by rendering the
// patterned drill at a known pose over a cluttered background, lit with another gain and tint than the renderer's; the
// aligner started from a perturbed pose must come back to the known one.
#include "trainers/tracking/render_align.h"
#include "trainers/tracking/gradient_align.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "data/metrics.h"
#include "data/synth_objects.h"
#include "data/synth_textures.h"
#include "test_support.h"

namespace vkp {
namespace {

constexpr int kWidth = 320, kHeight = 240;

Eigen::Matrix3d camera() {
  Eigen::Matrix3d K;
  K << 286.0, 0, 159.5, 0, 286.0, 119.5, 0, 0, 1;
  return K;
}

struct Scene {
  synth::SynthObject object = synth::make_object(6, 3);  // the drill, with its surface pattern
  rmtrack::Pose gt;
  std::vector<float> frame;     // planar RGB [3, H, W]
  std::vector<float> depth_mm;  // [H, W]: the object, and a wall 900 mm away behind it
  double diameter_m() const { return object.info.diameter_m; }
  metrics::Points points_m() const {
    metrics::Points p;
    for (size_t i = 0; i < object.mesh.vertex_count(); ++i)
      p.emplace_back(1e-3 * object.mesh.positions[3 * i], 1e-3 * object.mesh.positions[3 * i + 1],
                     1e-3 * object.mesh.positions[3 * i + 2]);
    return p;
  }
};

// The object at `gt` over a background image, times a gain and tint (as `vkpose synth sequence` lights frames).
Scene make_scene(const Eigen::Vector3d& t_m, bool surface_pattern = true) {
  Scene s;
  if (!surface_pattern) s.object = synth::make_object(6, 3, false);
  s.gt.R = (Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 2, 0.5).normalized())).toRotationMatrix();
  s.gt.t_m = t_m;
  Renderer renderer(test::device());
  renderer.add_mesh(s.object.mesh);
  RenderItem item;
  item.pose = render_pose_mm(s.gt);
  const Eigen::Matrix3d K = camera();
  item.intrinsics = {K(0, 0), K(1, 1), K(0, 2), K(1, 2)};
  const RenderedImage im = renderer.render({item}, kWidth, kHeight)[0];
  Rng rng(11, "align.background");
  const data::ImageU8 background = synth::background_image(kWidth, kHeight, rng);
  const double gain = 1.2, tint[3] = {1.05, 0.95, 1.0};
  const size_t hw = size_t(kWidth) * size_t(kHeight);
  s.frame.resize(3 * hw);
  s.depth_mm.resize(hw);
  for (size_t i = 0; i < hw; ++i) s.depth_mm[i] = im.mask[i] > 0.5f ? im.depth[i] : 900.0f;
  for (size_t i = 0; i < hw; ++i)
    for (size_t c = 0; c < 3; ++c)
      s.frame[c * hw + i] = im.mask[i] > 0.5f ? float(std::min(1.0, im.rgb[c * hw + i] * gain * tint[c]))
                                              : float(background.pixels[3 * i + c]) / 255.0f;
  return s;
}

rmtrack::Pose offset(const rmtrack::Pose& p, const Eigen::Vector3d& axis_angle, const Eigen::Vector3d& dt_m) {
  rmtrack::Pose q;
  q.R = Eigen::AngleAxisd(axis_angle.norm(), axis_angle.normalized()).toRotationMatrix() * p.R;
  q.t_m = p.t_m + dt_m;
  return q;
}

TEST(RenderAlign, RecoversTheFramesPoseFromAPerturbedStart) {
  const Scene s = make_scene({0.03, -0.02, 0.7});
  // 6 degrees about an axis across the line of sight and 3 about it, 12 mm across and 25 mm along it.
  const double deg = 3.14159265358979 / 180;
  const rmtrack::Pose start = offset(s.gt, Eigen::Vector3d(5 * deg, -3 * deg, 3 * deg), {0.008, -0.009, 0.025});
  RenderAligner aligner(test::device(), s.object.mesh, s.diameter_m());
  const RenderAlignStep a = aligner.align(start, camera(), s.frame, kWidth, kHeight, 4);
  ASSERT_TRUE(a.solved);
  EXPECT_GT(a.inliers, 200);
  EXPECT_LT(a.rms_px, 0.5);
  const double rot = metrics::rotation_error_deg(s.gt.R, a.pose.R), trans_mm = 1e3 * (a.pose.t_m - s.gt.t_m).norm();
  EXPECT_GT(metrics::rotation_error_deg(s.gt.R, start.R), 6.0);
  EXPECT_LT(rot, 0.5);
  EXPECT_LT(trans_mm, 3.0);
}

// One step from the perturbed start gets part of the way; each re-rendered step gets closer.
TEST(RenderAlign, EachStepReRendersAndGetsCloser) {
  const Scene s = make_scene({-0.02, 0.01, 0.65});
  const double deg = 3.14159265358979 / 180;
  const rmtrack::Pose start = offset(s.gt, Eigen::Vector3d(-6 * deg, 4 * deg, 0), {-0.01, 0.006, -0.03});
  RenderAligner aligner(test::device(), s.object.mesh, s.diameter_m());
  const metrics::Points points = s.points_m();
  auto add = [&](const rmtrack::Pose& p) { return metrics::add_m(points, s.gt, p); };
  const double e0 = add(start), e1 = add(aligner.align(start, camera(), s.frame, kWidth, kHeight, 1).pose),
               e3 = add(aligner.align(start, camera(), s.frame, kWidth, kHeight, 3).pose);
  EXPECT_LT(e1, 0.5 * e0);
  EXPECT_LT(e3, e1);
  EXPECT_LT(e3, 0.02 * s.diameter_m());
}

// An estimate that puts the object out of the frame leaves nothing to compare: the start is kept, unsolved.
TEST(RenderAlign, KeepsTheStartWhenTheObjectIsOutOfTheFrame) {
  const Scene s = make_scene({0.03, -0.02, 0.7});
  rmtrack::Pose away = s.gt;
  away.t_m.x() = 1.5;  // far to the right of a 320-pixel frame
  RenderAligner aligner(test::device(), s.object.mesh, s.diameter_m());
  const RenderAlignStep a = aligner.align(away, camera(), s.frame, kWidth, kHeight, 2);
  EXPECT_FALSE(a.solved);
  EXPECT_EQ(a.points, 0);
  EXPECT_EQ(a.pose.t_m, away.t_m);
  EXPECT_EQ(a.pose.R, away.R);
}

TEST(RenderAlign, RejectsMismatchedInputs) {
  const Scene s = make_scene({0.0, 0.0, 0.7});
  RenderedImage wrong;
  wrong.width = wrong.height = 64;
  const rmtrack::ViewFieldWindow w = align_window(s.gt, camera(), s.diameter_m());
  test::expect_error([&] { align_step(s.gt, camera(), wrong, w, s.frame, kWidth, kHeight); }, {"64x64", "128x128"});
  RenderAlignOptions o;
  o.render_px = 128;
  RenderedImage right;
  right.width = right.height = 128;
  test::expect_error([&] { align_step(s.gt, camera(), right, w, s.frame, kWidth, kHeight - 1, o); }, {"320x239"});
  rmtrack::ViewFieldWindow wide = w;
  wide.width *= 1.5;
  test::expect_error([&] { align_step(s.gt, camera(), right, wide, s.frame, kWidth, kHeight, o); }, {"square"});
  test::expect_error([&] { RenderAligner(test::device(), s.object.mesh, 0.0); }, {"diameter"});
  rmtrack::Pose behind = s.gt;
  behind.t_m.z() = -0.5;
  test::expect_error([&] { align_window(behind, camera(), s.diameter_m()); }, {"behind the camera"});
}

// Gradient alignment through the differentiable renderer (trainers/tracking/gradient_align.h) from the issue's
// first-pose errors: 10 degrees, 15 mm across the line of sight and 30 mm along it.
double rotation_error_deg(const rmtrack::Pose& a, const rmtrack::Pose& b) {
  return Eigen::AngleAxisd(a.R.transpose() * b.R).angle() * 180 / 3.14159265358979;
}

// The first-pose errors: 10 degrees, 15 mm across the line of sight and 30 mm along it.
rmtrack::Pose ten_degrees_off(const rmtrack::Pose& gt) {
  const double deg = 3.14159265358979 / 180;
  return offset(gt, 10 * deg * Eigen::Vector3d(0.6, -0.5, 0.62).normalized(), {0.0106, -0.0106, 0.030});
}

GradientAlignResult gradient_align(const Scene& s, const rmtrack::Pose& start, double depth_weight = 0) {
  GradientAlignOptions o;
  o.depth_weight = depth_weight;
  GradientAligner aligner(test::device(), s.object.mesh, s.diameter_m(), kWidth, kHeight, o);
  const GradientAlignResult r = aligner.align(start, camera(), s.frame, depth_weight > 0 ? s.depth_mm : std::vector<float>());
  const double rot = rotation_error_deg(r.pose, s.gt), trans_mm = 1e3 * (r.pose.t_m - s.gt.t_m).norm();
  testing::Test::RecordProperty("rotation_error_deg", std::to_string(rot));
  testing::Test::RecordProperty("translation_error_mm", std::to_string(trans_mm));
  EXPECT_LT(r.last_loss, r.first_loss);
  return r;
}

TEST(GradientAlign, RecoversThePoseFromTenDegreesAndThreeCentimetres) {
  const Scene s = make_scene({0.03, -0.02, 0.7});
  const rmtrack::Pose start = ten_degrees_off(s.gt);
  ASSERT_NEAR(rotation_error_deg(start, s.gt), 10.0, 1e-6);
  const GradientAlignResult r = gradient_align(s, start);
  EXPECT_LT(rotation_error_deg(r.pose, s.gt), 1.0);
  EXPECT_LT(1e3 * (r.pose.t_m - s.gt.t_m).norm(), 2.0);
}

// The same drill in plain colours (no surface pattern): uniform faces give optical flow little to follow, the
// silhouette still moves the gradient. Measured when written (ADD / diameter): start 0.170, gradient alignment
// 0.035 (1.06 deg, 6.0 mm, nearly all along the line of sight), four steps of flow alignment 0.037 (printed).
TEST(GradientAlign, BringsTheOneColourObjectWithinATenthOfItsDiameter) {
  const Scene s = make_scene({0.03, -0.02, 0.7}, false);
  const rmtrack::Pose start = ten_degrees_off(s.gt);
  const GradientAlignResult r = gradient_align(s, start);
  const metrics::Points points = s.points_m();
  const double add = metrics::add_m(points, s.gt, r.pose), add_start = metrics::add_m(points, s.gt, start);
  RenderAligner flow(test::device(), s.object.mesh, s.diameter_m());
  const RenderAlignStep f = flow.align(start, camera(), s.frame, kWidth, kHeight, 4);
  std::printf("one-colour drill, ADD / diameter: start %.3f, gradient alignment %.3f, flow alignment %.3f\n",
              add_start / s.diameter_m(), add / s.diameter_m(), metrics::add_m(points, s.gt, f.pose) / s.diameter_m());
  EXPECT_GT(add_start, 0.1 * s.diameter_m());
  EXPECT_LT(add, 0.1 * s.diameter_m());
  EXPECT_LT(rotation_error_deg(r.pose, s.gt), 2.0);
}

// With the frame's depth, the depth term fixes what the colour loss fixes worst on the one-colour drill: the
// distance along the line of sight. The bound for the patterned drill then holds for the plain one too.
// Measured when written: 0.11 deg, 0.12 mm (without depth 1.06 deg, 6.0 mm; weight 0.01: 0.12 deg, 0.18 mm).
TEST(GradientAlign, DepthTermRecoversTheOneColourObject) {
  const Scene s = make_scene({0.03, -0.02, 0.7}, false);
  const rmtrack::Pose start = ten_degrees_off(s.gt);
  const GradientAlignResult r = gradient_align(s, start, 0.1);
  const double rot = rotation_error_deg(r.pose, s.gt), trans_mm = 1e3 * (r.pose.t_m - s.gt.t_m).norm();
  std::printf("one-colour drill with depth: %.2f deg, %.2f mm (%.2f mm along the line of sight)\n", rot, trans_mm,
              1e3 * std::abs(r.pose.t_m.z() - s.gt.t_m.z()));
  EXPECT_LT(rot, 1.0);
  EXPECT_LT(trans_mm, 2.0);
}

TEST(GradientAlign, DepthWeightWithoutDepthFailsClearly) {
  const Scene s = make_scene({0.03, -0.02, 0.7}, false);
  GradientAlignOptions o;
  o.depth_weight = 0.1;
  o.iterations = 1;
  GradientAligner aligner(test::device(), s.object.mesh, s.diameter_m(), kWidth, kHeight, o);
  test::expect_error([&] { aligner.align(s.gt, camera(), s.frame); }, {"depth weight", "320x240"});
}

}  // namespace
}  // namespace vkp
