#pragma once
// Dropout: zeroes each element with probability p and scales the survivors by 1 / (1 - p).
#include "runtime/tensor.h"

namespace vkp {

// Identity when the graph is not training or p == 0 (Graph::training and Graph::seed are read when the op is
// added); p must be in [0, 1). The mask is a hash of the graph's seed, its per-run step counter, the op's position
// among the graph's dropouts and the element index, so a compiled step draws a fresh mask every replay, the same
// seed reproduces the same sequence, and the backward recomputes the mask instead of storing it.
Tensor dropout(Tensor x, float p);

}  // namespace vkp
