#pragma once
// Render-and-compare alignment by gradient descent through the differentiable renderer, on the device: the
// object rendered (antialiased) over a window around the start pose, compared with the frame's window by
// render_compare_loss (render/render_compare.h), minimized by Adam over the pose, every iteration one replay of one recorded step
// (render, loss, backward, update; no host work between iterations). Where the flow alignment
// (render_align.h) needs texture for its flow, this one also works on uniformly coloured objects: the gradient
// of the colour loss at the silhouette moves the silhouette (docs/differentiable-rendering.md).
//
// The pose is parameterized as PoET's 6-D rotation (two columns of R, layers/pose_geometry.h) and a translation,
// each the start plus an offset that Adam moves from zero.
#include <Eigen/Core>
#include <memory>
#include <vector>

#include "models/rmtrack_geometry.h"
#include "render/mesh.h"

namespace vkp {

class Device;

struct GradientAlignOptions {
  int render_px = 128;         // the window's side in rendered (and resampled frame) pixels
  double window_scale = 1.6;   // the window's side: window_scale * fx * diameter / tz frame pixels
  double blur_px = 1.0;        // both images blurred by a Gaussian of this many rendered pixels (0: none)
  int iterations = 150;
  double rotation_lr = 0.01;   // Adam's step on the 6-D rotation's entries (radians, about)
  double translation_lr = 3.0; // Adam's step on the translation (mm)
  // The learning rates decay as a cosine over the iterations to this fraction.
  double final_lr_fraction = 0.05;
  // With frames that have depth: the loss adds depth_weight times render_depth_loss (render/render_compare.h), its
  // residuals in units of depth_scale * the object's diameter. 0: colour only (align() then takes no depth).
  double depth_weight = 0;
  double depth_scale = 0.05;
};

struct GradientAlignResult {
  rmtrack::Pose pose;
  double first_loss = 0, last_loss = 0;  // the loss (colour, plus depth when weighted) at the first and last iteration
  std::vector<float> losses;             // every iteration's
};

class GradientAligner {
 public:
  GradientAligner(std::shared_ptr<Device> device, Mesh mesh_mm, double diameter_m, int frame_width, int frame_height,
                  GradientAlignOptions options = {});
  ~GradientAligner();
  // `frame` as planar RGB floats in [0, 1] ([3, height, width] of the size given at construction); `depth_mm`
  // [height, width] (0 where none), needed when options.depth_weight > 0 and unused otherwise.
  GradientAlignResult align(const rmtrack::Pose& start, const Eigen::Matrix3d& K, const std::vector<float>& frame,
                            const std::vector<float>& depth_mm = {});

 private:
  struct Step;
  std::unique_ptr<Step> step_;
  double diameter_m_;
  int width_, height_;
  GradientAlignOptions options_;
};

}  // namespace vkp
