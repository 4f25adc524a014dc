#pragma once
// Bilinear pooling (the event-camera pose paper, sec. 1: "aggregated using the outer product at each image location and
// pooled using a bilinear pooling operation", its ref. [17]): the outer products of the feature vectors at every
// location, averaged over the locations, then the signed square root and L2 normalization that bilinear CNNs apply (the
// paper names neither; both can be switched off).
#include "runtime/tensor.h"

namespace vkp {

struct BilinearPoolOptions {
  bool signed_sqrt = true;   // y = sign(z) sqrt(|z| + eps), elementwise
  bool l2_normalize = true;  // out = y / max(|y|, 1e-12) per sample
  float eps = 1e-8f;         // bounds d y / d z at z = 0 by 1 / (2 sqrt(eps)); y jumps by 2 sqrt(eps) there
};

// a [B, C, H, W] and b [B, D, H, W] -> [B, C D]: z[c D + d] = (1 / (H W)) sum_{h,w} a[c, h, w] b[d, h, w] (the mean
// of a_l b_l^T over the locations l, row-major), then the options' signed square root and L2 normalization.
Tensor bilinear_pool(Tensor a, Tensor b, BilinearPoolOptions options = {});
// The symmetric form of one feature map: bilinear_pool(x, x).
Tensor bilinear_pool(Tensor x, BilinearPoolOptions options = {});

}  // namespace vkp
