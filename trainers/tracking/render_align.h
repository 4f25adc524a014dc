#pragma once
// Render-and-compare alignment by dense optical flow: a classical refinement that `vkpose track --align N` runs
// after the network on every frame (not in the RMTrack paper, which regresses the pose only; the README's "Tracking
// with the alignment" measures what each part contributes).
//
// One alignment step: render the object at the current estimate into a square window around it (the renderer's
// crop, so the rendering's pixels are its model points, xyz); resample the frame over the same window; compute
// dense optical flow from the rendering to the frame and back (OpenCV's DIS, on grey images with the rendering's
// brightness matched to the frame's over the object); keep the object pixels away from the silhouette whose
// forward and backward flows agree; and fit the pose to those 2-D/3-D correspondences (OpenCV's iterative PnP,
// Levenberg-Marquardt from the current estimate, then again on the points the first fit explains). Each step
// re-renders at the new estimate, so the flow it needs shrinks as the steps converge.
#include <Eigen/Core>
#include <array>
#include <memory>
#include <vector>

#include "models/rmtrack_geometry.h"
#include "render/mesh.h"
#include "render/renderer.h"

namespace vkp {

class Device;

struct RenderAlignOptions {
  int render_px = 128;             // the window's side in rendered (and resampled frame) pixels
  double window_scale = 1.6;       // the window's side: window_scale * fx * diameter / tz frame pixels
  int erode_px = 3;                // object pixels closer than this to the silhouette are left out (rendered px)
  double max_round_trip_px = 1.0;  // forward + backward flow farther than this from zero: the pixel is left out
  int sample_stride = 2;           // every this many rendered pixels in x and y
  double inlier_px = 1.5;          // the refit keeps points within this reprojection error of the first fit
  int min_points = 40;             // fewer usable points: the step keeps its start
};

struct RenderAlignStep {
  rmtrack::Pose pose;  // the fit, or the start when !solved
  int points = 0;      // correspondences that passed the silhouette and round-trip tests
  int inliers = 0;     // those the refit used
  double rms_px = 0;   // their reprojection error after the refit (rendered px)
  bool solved = false;
};

// The renderer's pose (R row-major, t in mm) of a pose in metres.
std::array<double, 12> render_pose_mm(const rmtrack::Pose& pose);

// The square window (frame pixels, the renderer's crop convention) an alignment step renders and compares.
rmtrack::ViewFieldWindow align_window(const rmtrack::Pose& pose, const Eigen::Matrix3d& K, double diameter_m,
                                      const RenderAlignOptions& options = {});

// One step without a device: `rendering` is the object at `source` rendered over `window` at render_px x
// render_px (rgb, mask and xyz), `frame` the image as planar RGB floats in [0, 1] ([3, height, width]).
RenderAlignStep align_step(const rmtrack::Pose& source, const Eigen::Matrix3d& K, const RenderedImage& rendering,
                           const rmtrack::ViewFieldWindow& window, const std::vector<float>& frame, int width,
                           int height, const RenderAlignOptions& options = {});

// The steps with their renderings: one mesh, rendered on `device`.
class RenderAligner {
 public:
  RenderAligner(std::shared_ptr<Device> device, Mesh mesh_mm, double diameter_m, RenderAlignOptions options = {});
  ~RenderAligner();
  // `steps` alignment steps from `start`; each unsolved step keeps its start. The last step's figures, with the
  // final pose.
  RenderAlignStep align(const rmtrack::Pose& start, const Eigen::Matrix3d& K, const std::vector<float>& frame,
                        int width, int height, int steps);

 private:
  std::unique_ptr<Renderer> renderer_;
  double diameter_m_;
  RenderAlignOptions options_;
};

}  // namespace vkp
