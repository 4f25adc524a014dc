#include "layers/group_norm.h"

#include "layers/ops/eltwise.h"
#include "layers/ops/norm.h"
#include "layers/ops/shape.h"
#include "runtime/error.h"

namespace vkp {

Tensor group_norm(Tensor x, int64_t groups, Tensor gamma, Tensor beta, float eps) {
  if (!x.valid() || x.rank() < 2)
    fail("group_norm: input must be [N, C, ...], is {}", x.valid() ? shape_str(x.shape()) : std::string("invalid"));
  const int64_t n = x.dim(0), c = x.dim(1);
  if (groups <= 0 || c % groups != 0)
    fail("group_norm: {} channels of '{}' do not split into {} groups", c, x.name(), groups);
  for (const Tensor* t : {&gamma, &beta})
    if (t->valid() && (t->rank() != 1 || t->dim(0) != c))
      fail("group_norm: affine '{}' is {}, expected [{}]", t->name(), shape_str(t->shape()), c);
  // Channels-first layout: a group's C/G channels and their spatial values are contiguous.
  Tensor normalized = reshape(layer_norm(reshape(x, {n, groups, x.numel() / (n * groups)}), {}, {}, eps), x.shape());
  Shape affine(size_t(x.rank()), 1);
  affine[1] = c;
  if (gamma.valid()) normalized = mul(normalized, reshape(gamma, affine));
  if (beta.valid()) normalized = add(normalized, reshape(beta, affine));
  return normalized;
}

GroupNorm::GroupNorm(Graph& g, const std::string& name, int64_t groups_, int64_t channels, float eps_)
    : groups(groups_),
      weight(g.parameter(name + ".weight", {channels}, Init::constant(1.0))),
      bias(g.parameter(name + ".bias", {channels}, Init::zeros())),
      eps(eps_) {
  if (groups <= 0 || channels % groups != 0)
    fail("GroupNorm '{}': {} channels do not split into {} groups", name, channels, groups);
}

Tensor GroupNorm::operator()(Tensor x) const { return group_norm(x, groups, weight, bias, eps); }

}  // namespace vkp
