#pragma once
// The self-attention distillation step of PoseLecTr (the PoseLecTr paper's eq. 11, after Informer's distilling layer):
//   X_{l+1} = AvgPool(ReLU(Conv1d_k3(X_l)))
// over the token axis of x [B, T, C] (the paper's Conv1d runs "in the time dimension" with kernel width 3, padding 1
// keeps T). The paper's text pools with stride 3 while its Fig. 2 halves the sequence per section; the default here
// halves (kernel = stride = 2) and DistillationOptions{3, 3} follows the text.
#include <string>

#include "runtime/graph.h"

namespace vkp {

struct DistillationOptions {
  int pool_kernel = 2;
  int pool_stride = 2;
  int pool_padding = 0;  // zeros counted in the divisor, as AvgPool1d's count_include_pad
  // Odd lengths round up: T' = ceil((T + 2 padding - kernel) / stride) + 1, the last window clipped to the sequence
  // (the mean of the tokens it holds), so no token is dropped and T = 1 stays 1. false rounds down (PyTorch's
  // default), dropping the tokens past the last full window.
  bool ceil_mode = true;
};

// x [B, T, C_in], weight [C_out, C_in, 3] (nn.Conv1d's layout), bias [C_out] or an invalid Tensor() ->
// [B, T', C_out]. The ReLU rides in the convolution's epilogue.
Tensor self_attention_distillation(Tensor x, Tensor weight, Tensor bias, const DistillationOptions& options = {});

// The block with its parameters "<name>.conv.weight" [C_out, C_in, 3] and "<name>.conv.bias" [C_out], initialized as
// nn.Conv1d does: U(-1/sqrt(3 C_in), 1/sqrt(3 C_in)).
class SelfAttentionDistillation {
 public:
  SelfAttentionDistillation(Graph& g, const std::string& name, int64_t channels, DistillationOptions options = {},
                            int64_t out_channels = -1);  // -1: as many as in
  Tensor operator()(Tensor x) const;

  Tensor weight, bias;
  DistillationOptions options;
};

}  // namespace vkp
