#include "layers/linear.h"

#include "layers/ops/matmul.h"

namespace vkp {

Linear::Linear(Graph& g, const std::string& name, int64_t in_features, int64_t out_features, bool with_bias) {
  weight = g.parameter(name + ".weight", {out_features, in_features}, Init::fan_in_uniform(in_features));
  if (with_bias) bias = g.parameter(name + ".bias", {out_features}, Init::fan_in_uniform(in_features));
}

Tensor Linear::operator()(Tensor x, Activation act) const { return linear(x, weight, bias, act); }

}  // namespace vkp
