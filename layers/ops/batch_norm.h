#pragma once
// Batch normalization over NCHW (statistics per channel), the nn.BatchNorm2d module, and conv+BN folding.
#include <string>
#include <vector>

#include "layers/ops/eltwise.h"
#include "runtime/graph.h"

namespace vkp {

enum class BatchNormMode {
  Train,   // batch statistics (biased variance); running statistics updated in place
  Eval,    // running statistics; differentiable with respect to x, gamma and beta
  Frozen,  // as Eval, but gamma and beta get no gradient (FrozenBatchNorm2d of detection backbones)
};
const char* batch_norm_mode_name(BatchNormMode mode);

// y = (x - mean[c]) / sqrt(var[c] + eps) * gamma[c] + beta[c] for x of shape [N, C, H, W]. gamma and beta have
// shape [C]; either may be an invalid Tensor() (affine = False). running_mean and running_var ([C]) are required;
// Train mode updates them on the device as PyTorch does, running = (1 - momentum) * running + momentum * batch
// with the unbiased batch variance, and needs more than one value per channel. No gradient ever flows to the
// running statistics.
Tensor batch_norm2d(Tensor x, Tensor gamma, Tensor beta, Tensor running_mean, Tensor running_var, BatchNormMode mode,
                    float momentum = 0.1f, float eps = 1e-5f);

// act(batch_norm2d(x) + residual) in the same one pass over x: the end of a residual block (BN, the skip sum and
// the ReLU). `act` is None or ReLU; `residual` has x's shape, or is an invalid Tensor(). The backward masks the
// gradient by the output inside BN's own kernels when there is no residual (which would need the masked
// gradient too).
Tensor batch_norm2d(Tensor x, Tensor gamma, Tensor beta, Tensor running_mean, Tensor running_var, BatchNormMode mode,
                    float momentum, float eps, Activation act, Tensor residual = Tensor());

// nn.BatchNorm2d(channels): weight (ones), bias (zeros), running_mean (zeros), running_var (ones), named
// "<name>.weight" ... as torchvision's state dicts (num_batches_tracked is not kept: it only matters for
// momentum = None). The running statistics are parameters, so checkpoints and every graph over the same
// ParameterStore share them, but they do not require a gradient, so optimizers leave them alone.
class BatchNorm2d {
 public:
  BatchNorm2d(Graph& g, const std::string& name, int64_t channels, float momentum = 0.1f, float eps = 1e-5f);
  // Train when the graph is training (Graph::training), Eval otherwise; Frozen whenever `frozen` is set.
  Tensor operator()(Tensor x) const;
  Tensor operator()(Tensor x, BatchNormMode mode) const;
  // act(BN(x) + residual) as one op (see the fused batch_norm2d), in the mode operator()(x) would choose.
  Tensor operator()(Tensor x, Activation act, Tensor residual = Tensor()) const;

  Tensor weight, bias, running_mean, running_var;
  float momentum, eps;
  bool frozen = false;
};

// Folds an inference-mode BN into the convolution before it: W'[o] = W[o] * s[o], b'[o] = (b[o] - mean[o]) * s[o]
// + beta[o] with s = gamma / sqrt(var + eps). `conv_weight` is [C_out, ...] row-major (C_out = gamma.size());
// an empty `conv_bias` means a convolution without bias. Host-side, in float64.
struct FoldedConv {
  std::vector<float> weight, bias;
};
FoldedConv fold_conv_bn(const std::vector<float>& conv_weight, const std::vector<float>& conv_bias,
                        const std::vector<float>& gamma, const std::vector<float>& beta,
                        const std::vector<float>& running_mean, const std::vector<float>& running_var,
                        float eps = 1e-5f);

}  // namespace vkp
