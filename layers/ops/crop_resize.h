#pragma once
// Crop-and-resize with a window per batch item: the frame crop a render-and-compare tracker compares with the
// rendering of the same window (render() with crops). Bilinear, zeros outside the image.
#include <cstdint>

#include "runtime/tensor.h"

namespace vkp {

// image [N, C, H, W], crops [N, 4] = (x0, y0, width, height) in image pixels -> [N, C, out_h, out_w].
// Pixel centres sit at integer coordinates and the window starts at the left/top edge of pixel (x0, y0), as in
// render(): output pixel (j, i) samples the image at
//   x = x0 - 0.5 + (i + 0.5) * width / out_w,   y = y0 - 0.5 + (j + 0.5) * height / out_h
// with bilinear weights from the four neighbouring pixels, those outside the image counting as 0
// (grid_sample(padding_mode = 'zeros', align_corners = False) over the window). Windows need positive sizes.
// The image gets a gradient (a deterministic gather: each input pixel sums the outputs that read it); the crop
// windows get none (they are data: the tracker's previous pose, not a learned quantity).
Tensor crop_resize(Tensor image, Tensor crops, int64_t out_h, int64_t out_w);

}  // namespace vkp
