#pragma once
// The render-and-compare loss that pose refinement through the differentiable renderer minimizes (the gradient
// alignment, trainers/tracking/gradient_align.h, and RMTrack's optional self-supervised term): the antialiased
// rendering, scaled per channel by the least-squares gain that best matches it to the frame's window (the frame's
// lighting is not the renderer's) and composited over the window's mean colour, against the window, both blurred:
//
//   mean( (blur(g * rgb + (1 - mask) * b) - blur(window))^2 )
//
// Compositing over the window's mean colour b makes the silhouette count: where the object is not, the loss is the
// clutter's spread about its mean whatever the pose; moving the silhouette over a pixel of clutter costs, in
// expectation, the object colour's distance to that mean, and over a pixel of the object it gains it (a composite
// over the frame itself would be degenerate: an empty rendering would match it perfectly). The Gaussian blur keeps
// the loss smooth at the scale of a pixel. docs/differentiable-rendering.md.
#include "render/renderer.h"

namespace vkp {

// rendering: of RenderSettings::antialias, rgb [B, 3, S, S] and mask [B, 1, S, S]; window [B, 3, S, S] (the
// frame resampled over the rendered window, crop_resize). blur_px: the Gaussian's standard deviation in rendered
// pixels (0: none). Returns the scalar loss.
Tensor render_compare_loss(const RenderTensors& rendering, Tensor window, double blur_px);

// The depth term beside it, for frames with depth: over the pixels the rendering covers (RenderTensors::coverage)
// where the frame has a depth, the mean of rho(x) = x^2 / (x^2 + 1) of x = (rendered - observed) / scale_mm, which
// counts a residual of scale_mm half and stops growing beyond a few (occluders, wrong depth). The rendered depth's
// gradient moves the surface along the line of sight, the direction a colour loss fixes worst. observed [B, 2, S, S]:
// the frame's depth in mm (0: none) and its indicator (1 where it has depth, 0 where not), both resampled over the
// window (crop_resize): their ratio undoes the bilinear blend with pixels without depth.
Tensor render_depth_loss(const RenderTensors& rendering, Tensor observed, double scale_mm);

// sum / max(count, 1) for counts of whole elements: a mean over what counted, 0 rather than 0 / 0 when nothing did.
Tensor mean_over_count(Tensor sum, Tensor count);

// Per-channel Gaussian blur of x [N, 3, H, W] (standard deviation sigma pixels, zero padding), as two 1-D
// depthwise convolutions.
Tensor gaussian_blur(Tensor x, double sigma);

}  // namespace vkp
