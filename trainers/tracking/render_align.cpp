#include "trainers/tracking/render_align.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "runtime/error.h"

namespace vkp {

namespace {

// Grey levels of planar RGB (Rec. 601 weights).
constexpr float kGrey[3] = {0.299f, 0.587f, 0.114f};

cv::Mat1f grey_of_planar(const std::vector<float>& planar, int width, int height) {
  const size_t hw = size_t(width) * size_t(height);
  cv::Mat1f grey(height, width);
  for (size_t i = 0; i < hw; ++i)
    grey(int(i / size_t(width)), int(i % size_t(width))) =
        kGrey[0] * planar[i] + kGrey[1] * planar[hw + i] + kGrey[2] * planar[2 * hw + i];
  return grey;
}

cv::Mat1b to_u8(const cv::Mat1f& grey, double gain) {
  cv::Mat1b out;
  grey.convertTo(out, CV_8U, 255.0 * gain);
  return out;
}

bool fit_pnp(const std::vector<cv::Point3d>& model, const std::vector<cv::Point2d>& image, const cv::Matx33d& K,
             cv::Vec3d& rvec, cv::Vec3d& tvec) {
  if (!cv::solvePnP(model, image, K, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE)) return false;
  return tvec[2] > 0 && std::isfinite(tvec[0] + tvec[1] + tvec[2] + rvec[0] + rvec[1] + rvec[2]);
}

}  // namespace

std::array<double, 12> render_pose_mm(const rmtrack::Pose& p) {
  std::array<double, 9> R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R[size_t(3 * r + c)] = p.R(r, c);
  return make_pose(R, {1e3 * p.t_m.x(), 1e3 * p.t_m.y(), 1e3 * p.t_m.z()});
}

rmtrack::ViewFieldWindow align_window(const rmtrack::Pose& pose, const Eigen::Matrix3d& K, double diameter_m,
                                      const RenderAlignOptions& o) {
  if (!(pose.t_m.z() > 0)) fail("align: the object is at tz = {} m (behind the camera)", pose.t_m.z());
  const double side = o.window_scale * K(0, 0) * diameter_m / pose.t_m.z();
  const double cx = K(0, 0) * pose.t_m.x() / pose.t_m.z() + K(0, 2);
  const double cy = K(1, 1) * pose.t_m.y() / pose.t_m.z() + K(1, 2);
  return {cx + 0.5 - 0.5 * side, cy + 0.5 - 0.5 * side, side, side};
}

RenderAlignStep align_step(const rmtrack::Pose& source, const Eigen::Matrix3d& K, const RenderedImage& r,
                           const rmtrack::ViewFieldWindow& window, const std::vector<float>& frame, int width,
                           int height, const RenderAlignOptions& o) {
  const int S = o.render_px;
  if (r.width != S || r.height != S)
    fail("align: rendering is {}x{}, the step compares {}x{} windows", r.width, r.height, S, S);
  if (frame.size() != 3 * size_t(width) * size_t(height))
    fail("align: frame has {} values for {}x{} RGB", frame.size(), width, height);
  if (!(window.width > 0) || std::abs(window.width - window.height) > 1e-9 * window.width)
    fail("align: the window is {} x {} frame pixels; the step compares square windows (align_window)", window.width,
         window.height);
  RenderAlignStep step;
  step.pose = source;

  // The frame over the window, at the rendering's pixels: crop pixel u sits at frame x = a u + b (the renderer's
  // crop convention, crop_intrinsics); pixels that fall outside the frame are not compared.
  const double a = window.width / S, b = window.x0 + 0.5 * a - 0.5, c = window.y0 + 0.5 * a - 0.5;
  const cv::Matx23d to_frame(a, 0, b, 0, a, c);
  const cv::Mat1f frame_grey = grey_of_planar(frame, width, height);
  cv::Mat1f seen;
  cv::warpAffine(frame_grey, seen, to_frame, cv::Size(S, S), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                 cv::BORDER_REPLICATE);
  auto in_frame = [&](int x, int y) {
    const double fx = a * x + b, fy = a * y + c;
    return fx >= 0 && fy >= 0 && fx <= width - 1 && fy <= height - 1;
  };
  const cv::Mat1f rendered = grey_of_planar(r.rgb, S, S);

  // Object pixels away from the silhouette (the flow there mixes in the background) and inside the frame.
  cv::Mat1b mask(S, S);
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) mask(y, x) = r.mask[size_t(y) * size_t(S) + size_t(x)] > 0.5f ? 255 : 0;
  cv::Mat1b inner;
  const int erode_side = 2 * o.erode_px + 1;
  cv::erode(mask, inner, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(erode_side, erode_side)));
  double sum_rendered = 0, sum_seen = 0;
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x)
      if (inner(y, x) && in_frame(x, y)) sum_rendered += rendered(y, x), sum_seen += seen(y, x);
  if (!(sum_rendered > 0)) return step;
  // The frame's lighting differs from the renderer's by a gain (and tint): match the rendering's brightness over
  // the object to the frame's, as DIS compares intensities.
  const double gain = sum_seen / sum_rendered;
  const cv::Mat1b seen8 = to_u8(seen, 1.0);
  cv::Mat1b rendered8 = to_u8(rendered, std::min(gain, 4.0));
  // Off the object, the rendering shows the frame itself, so the background's flow is zero and DIS's patches
  // along the silhouette see the same surroundings in both images.
  seen8.copyTo(rendered8, mask == 0);

  cv::Ptr<cv::DISOpticalFlow> dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  dis->setFinestScale(0);
  cv::Mat2f forward, backward;
  dis->calc(rendered8, seen8, forward);
  dis->calc(seen8, rendered8, backward);

  std::vector<cv::Point3d> model;
  std::vector<cv::Point2d> image;
  const size_t plane = size_t(S) * size_t(S);
  for (int y = 0; y < S; y += o.sample_stride)
    for (int x = 0; x < S; x += o.sample_stride) {
      if (!inner(y, x) || !in_frame(x, y)) continue;
      const cv::Vec2f f = forward(y, x);
      const double tx = x + f[0], ty = y + f[1];
      if (!(tx >= 0 && ty >= 0 && tx <= S - 1 && ty <= S - 1)) continue;
      // The backward flow at the target, bilinear: a pixel whose round trip does not come home is occluded or
      // mismatched.
      const int x0 = std::min(int(tx), S - 2), y0 = std::min(int(ty), S - 2);
      const double wx = tx - x0, wy = ty - y0;
      cv::Vec2d back(0, 0);
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
          const cv::Vec2f v = backward(y0 + dy, x0 + dx);
          const double w = (dx ? wx : 1 - wx) * (dy ? wy : 1 - wy);
          back[0] += w * v[0], back[1] += w * v[1];
        }
      if (std::hypot(f[0] + back[0], f[1] + back[1]) > o.max_round_trip_px) continue;
      const size_t p = size_t(y) * size_t(S) + size_t(x);
      model.emplace_back(1e-3 * r.xyz[p], 1e-3 * r.xyz[plane + p], 1e-3 * r.xyz[2 * plane + p]);  // metres
      image.emplace_back(tx, ty);
    }
  step.points = int(model.size());
  if (step.points < std::max(o.min_points, 6)) return step;

  const std::array<double, 4> k = rmtrack::crop_intrinsics(K, window, S);
  const cv::Matx33d Kc(k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1);
  cv::Matx33d R;
  cv::eigen2cv(source.R, R);
  cv::Vec3d rvec, tvec(source.t_m.x(), source.t_m.y(), source.t_m.z());
  cv::Rodrigues(R, rvec);
  if (!fit_pnp(model, image, Kc, rvec, tvec)) return step;
  // Refit on the points the first fit explains.
  std::vector<cv::Point2d> projected;
  cv::projectPoints(model, rvec, tvec, Kc, cv::noArray(), projected);
  std::vector<cv::Point3d> kept_model;
  std::vector<cv::Point2d> kept_image;
  for (size_t i = 0; i < model.size(); ++i)
    if (cv::norm(projected[i] - image[i]) <= o.inlier_px)
      kept_model.push_back(model[i]), kept_image.push_back(image[i]);
  step.inliers = int(kept_model.size());
  if (step.inliers < std::max(o.min_points, 6) || !fit_pnp(kept_model, kept_image, Kc, rvec, tvec)) return step;
  cv::projectPoints(kept_model, rvec, tvec, Kc, cv::noArray(), projected);
  double sq = 0;
  for (size_t i = 0; i < kept_model.size(); ++i) sq += std::pow(cv::norm(projected[i] - kept_image[i]), 2);
  step.rms_px = std::sqrt(sq / double(kept_model.size()));
  cv::Rodrigues(rvec, R);
  cv::cv2eigen(R, step.pose.R);
  step.pose.t_m = Eigen::Vector3d(tvec[0], tvec[1], tvec[2]);
  step.solved = true;
  return step;
}

RenderAligner::RenderAligner(std::shared_ptr<Device> device, Mesh mesh_mm, double diameter_m, RenderAlignOptions o)
    : renderer_(std::make_unique<Renderer>(std::move(device))), diameter_m_(diameter_m), options_(o) {
  if (!(diameter_m > 0)) fail("align: object diameter {} m", diameter_m);
  if (o.render_px < 16) fail("align: render_px {} (at least 16)", o.render_px);
  renderer_->add_mesh(std::move(mesh_mm));
}

RenderAligner::~RenderAligner() = default;

RenderAlignStep RenderAligner::align(const rmtrack::Pose& start, const Eigen::Matrix3d& K,
                                     const std::vector<float>& frame, int width, int height, int steps) {
  RenderAlignStep last;
  last.pose = start;
  rmtrack::Pose pose = start;
  for (int i = 0; i < steps; ++i) {
    const rmtrack::ViewFieldWindow w = align_window(pose, K, diameter_m_, options_);
    RenderItem item;
    item.pose = render_pose_mm(pose);
    item.intrinsics = {K(0, 0), K(1, 1), K(0, 2), K(1, 2)};
    item.crop = CropWindow{w.x0, w.y0, w.width, w.height};
    const RenderedImage im = renderer_->render({item}, options_.render_px, options_.render_px)[0];
    last = align_step(pose, K, im, w, frame, width, height, options_);
    // A fit that puts the object behind (or nearly at) the camera is not taken.
    if (last.solved && last.pose.t_m.z() > 0.1 * pose.t_m.z())
      pose = last.pose;
    else
      last.solved = false;
  }
  last.pose = pose;
  return last;
}

}  // namespace vkp
