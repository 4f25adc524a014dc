#pragma once
// scene_gt_info.json entries from rendered masks, shared by the synthetic generators (synth_bop.cpp) and the
// labeler's output (label/label_output.cpp).
#include <array>
#include <vector>

#include "data/bop.h"

namespace vkp {
struct CameraIntrinsics;
}

namespace vkp::synth {

// scene_gt_info.json as the BOP toolkit's scripts/calc_gt_info.py computes it, boxes as its misc.calc_2d_bbox:
// [x_min, y_min, x_max - x_min, y_max - y_min] over the pixel coordinates, unclipped (a 3-pixel-wide mask has w 2).
// - The object's full silhouette is rendered alone on an enlarged canvas, 3 width x 3 height with the principal
//   point shifted by (width, height) (silhouette_canvas), so the parts outside the image are kept.
// - px_count_all: that silhouette's pixels; bbox_obj: its box in image coordinates (x_min < 0 for an object cut by
//   the left border); px_count_valid: its pixels inside the image with a depth measurement; px_count_visib and
//   bbox_visib: the visible mask's; visib_fract = px_count_visib / px_count_all (0 for an empty silhouette), so
//   an object cut by the image border has visib_fract < 1.
// - bbox_obj and bbox_visib are [-1, -1, -1, -1] when px_count_visib is 0.
CameraIntrinsics silhouette_canvas(const CameraIntrinsics& k, int width, int height);
// The image's part of a canvas silhouette (what mask/ holds), width x height.
data::ImageU8 image_part(const data::ImageU8& canvas_silhouette, int width, int height);
// canvas_silhouette 3W x 3H and mask_visib W x H (0/255); depth_valid[y * W + x]: the image has depth there.
bop::GtInfo gt_info_of_canvas(const data::ImageU8& canvas_silhouette, const data::ImageU8& mask_visib,
                              const std::vector<bool>& depth_valid);

// The box of a mask's nonzero pixels (calc_2d_bbox above), [-1, -1, -1, -1] for none.
std::array<int, 4> mask_box(const data::ImageU8& mask);

}  // namespace vkp::synth
