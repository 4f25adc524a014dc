#pragma once
// Shape ops: views and copies that move elements without arithmetic.
#include <cstdint>
#include <vector>

#include "runtime/tensor.h"

namespace vkp {

// Same elements, new shape (no copy: a view of the same bytes). One dimension may be -1.
Tensor reshape(Tensor x, Shape shape);
// Axes [start_axis, rank) merged into one (a reshape).
Tensor flatten(Tensor x, int start_axis = 1);

// y.shape[d] = x.shape[order[d]] (a copy). Up to rank 6 after merging axes that stay adjacent.
Tensor permute(Tensor x, std::vector<int> order);
Tensor transpose(Tensor x, int a, int b);

// Inputs joined along `axis`; all other dimensions must match.
Tensor concat(const std::vector<Tensor>& xs, int axis);
// Elements start, start + step, ... (< end) along `axis`, Python-style: negative start/end count from the end and
// both are clamped to the axis. step >= 1; an empty result is an error.
Tensor slice(Tensor x, int axis, int64_t start, int64_t end, int64_t step = 1);

// y = x with axis `axis` replaced by the rows index[0..m) (index: 1-D i32). The kernel writes 0 for an index
// outside [0, x.dim(axis)) (it never clamps); indices known on the host (constants, eager tensors) are checked
// and rejected there instead. The backward sums repeated indices deterministically.
Tensor index_select(Tensor x, int axis, Tensor index);
// The slabs x[..., k, ...] of `axis` as separate tensors (copies without that axis), as torch.unbind. The backward
// writes the gradients into their slabs of one tensor (zeros for a slab without one): no fill, no accumulation.
std::vector<Tensor> unbind(Tensor x, int axis = 0);

}  // namespace vkp
