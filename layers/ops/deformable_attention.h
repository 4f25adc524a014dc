#pragma once
// Multi-scale deformable attention, the sampling core of Deformable DETR's MSDeformAttn (Zhu et al. 2021,
// eq. 3), which PoET and STPose use; the module around it is layers/ms_deform_attn.h.
//
// For batch entry n, query q, head m: out[n, q, m*D + d] = sum over levels l and points p of
//   a[n, q, m, l, p] * bilinear(value level l, head m, column d) at sampling_locations[n, q, m, l, p]
// with locations normalized to [0, 1] per level, (x, y) order, sampled at h = y H_l - 0.5, w = x W_l - 0.5
// (grid_sample with align_corners=False) and zero padding: corners outside the map count as 0, a location
// with h <= -1, h >= H_l, w <= -1 or w >= W_l samples 0 and gets zero gradients (the official kernel's test).
//
// Backward: grad_value scatters a * corner weight * grad_out into the four corners; grad_a = grad_out . sample;
// grad_location = (W_l, H_l) * a * grad_out . d sample / d(w, h). The value gradient has two forms:
//   Deterministic: the backward writes each sample's four corner coefficients and its top-left cell; one
//     kernel per (n, m, level) sorts the samples into per-cell buckets by a stable counting sort, and one
//     invocation per value row gathers from the four cells around it in a fixed order. Bit-identical runs.
//   Atomic: float32 atomic adds straight into grad_value (needs shaderBufferFloat32AtomicAdd); the order of
//     the additions, and so the last bits of the result, vary between runs on a parallel device.
// Default (Auto): Deterministic on the CPU profile: on lavapipe its backward is about 4x faster than the atomic
// one at STPose's encoder size (each float atomic is a compare-and-swap loop there; `vkpose bench deform`).
// Atomic on the GPU profile where the device has float atomics (the counting sort runs one invocation per
// (n, m, level), which suits a CPU better than a GPU). A device without float atomics always takes the
// deterministic form, whatever was asked.
#include <cstdint>
#include <vector>

#include "runtime/tensor.h"

namespace vkp {

struct DeviceProfile;

struct SpatialShape {
  int64_t h = 0, w = 0;
};

enum class DeformValueGrad { Auto, Deterministic, Atomic };

struct DeformAttnOptions {
  DeformValueGrad value_grad = DeformValueGrad::Auto;
};

// The levels' offsets into the flattened spatial axis: 0, H_0 W_0, H_0 W_0 + H_1 W_1, ...
std::vector<int64_t> level_start_index(const std::vector<SpatialShape>& spatial_shapes);
int64_t total_spatial_size(const std::vector<SpatialShape>& spatial_shapes);

// The value-gradient form a device takes for `requested` (Auto resolved, Atomic only with float atomics).
DeformValueGrad resolve_value_grad(const DeviceProfile& profile, DeformValueGrad requested);

// value [N, S, M, D] with S = sum_l H_l W_l (levels stacked along S in the order given, each row-major),
// sampling_locations [N, Q, M, L, P, 2], attention_weights [N, Q, M, L, P] -> [N, Q, M * D].
// At most 8 levels. D, L and P are specialization constants of the kernels.
Tensor ms_deform_attn_core(Tensor value, const std::vector<SpatialShape>& spatial_shapes, Tensor sampling_locations,
                           Tensor attention_weights, DeformAttnOptions options = {});

}  // namespace vkp
