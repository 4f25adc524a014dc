#pragma once
// Shape ops: views and copies that move elements without arithmetic.
#include "runtime/tensor.h"

namespace vkp {

// Same elements, new shape (no copy: a view of the same bytes). One dimension may be -1.
Tensor reshape(Tensor x, Shape shape);

}  // namespace vkp
