#pragma once
// Float64 references for matmul and linear.
#include <cmath>
#include <vector>

#include "layers/ops/eltwise.h"
#include "runtime/tensor.h"

namespace vkp::ref {

using Values = std::vector<double>;

// op(a) op(b) with batch broadcasting as matmul does: equal leading dimensions, or one operand rank 2.
inline Values matmul(const Values& a, const Shape& sa, const Values& b, const Shape& sb, bool ta, bool tb) {
  int64_t m = ta ? sa.back() : sa[sa.size() - 2], k = ta ? sa[sa.size() - 2] : sa.back();
  int64_t n = tb ? sb[sb.size() - 2] : sb.back();
  int64_t batch_a = numel(sa) / (m * k), batch_b = numel(sb) / (k * n);
  int64_t batch = std::max(batch_a, batch_b);
  Values c(size_t(batch * m * n), 0.0);
  for (int64_t bi = 0; bi < batch; ++bi) {
    const double* pa = a.data() + (batch_a > 1 ? bi * m * k : 0);
    const double* pb = b.data() + (batch_b > 1 ? bi * k * n : 0);
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) {
        double s = 0;
        for (int64_t p = 0; p < k; ++p) s += pa[ta ? p * m + i : i * k + p] * pb[tb ? j * k + p : p * n + j];
        c[size_t((bi * m + i) * n + j)] = s;
      }
  }
  return c;
}

inline double activation(Activation act, double x) {
  switch (act) {
    case Activation::None: return x;
    case Activation::ReLU: return x > 0 ? x : 0;
    case Activation::ELU: return x > 0 ? x : std::exp(x) - 1;  // alpha = 1, as linear() uses
    case Activation::GELU: return 0.5 * x * (1.0 + std::erf(x / std::sqrt(2.0)));
    case Activation::Sigmoid: return 1 / (1 + std::exp(-x));
    case Activation::Tanh: return std::tanh(x);
  }
  return x;
}

// act(y + residual) elementwise: a residual block's skip sum and activation after its last product.
inline Values add_activate(Values y, const Values& residual, Activation act) {
  for (size_t i = 0; i < y.size(); ++i) y[i] = activation(act, y[i] + residual[i]);
  return y;
}

// act(x w^T + bias): x [..., in], w [out, in], bias [out] or empty.
inline Values linear(const Values& x, const Shape& sx, const Values& w, const Shape& sw, const Values& bias,
                     Activation act) {
  Shape rows_x = {numel(sx) / sx.back(), sx.back()};
  Values y = matmul(x, rows_x, w, sw, false, true);
  int64_t out = sw[0];
  for (size_t i = 0; i < y.size(); ++i)
    y[i] = activation(act, y[i] + (bias.empty() ? 0.0 : bias[i % size_t(out)]));
  return y;
}

}  // namespace vkp::ref
