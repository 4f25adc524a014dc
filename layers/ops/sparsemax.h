#pragma once
// Sparsemax over the last axis (Martins and Astudillo 2016): the Euclidean projection of each row onto the
// probability simplex, p = max(z - tau, 0) with tau such that sum(p) = 1. Unlike softmax it gives exact zeros.
#include "runtime/tensor.h"

namespace vkp {

// tau is found without sorting (a multisection bracket, then Michelot's exact fixed point); rows of any length,
// ties included: a row of length 1 gives 1, k tied maxima far above the rest give 1/k each. The backward is
// dz_i = [p_i > 0] (dp_i - mean of dp over the support).
Tensor sparsemax(Tensor z);

}  // namespace vkp
