#pragma once
// Helpers for checking whole modules (transformer layers, ViT) against float64 references: random parameter
// values written into an eager graph, error measures, and central finite differences of a reference objective.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "reference/transformer_ref.h"
#include "runtime/graph.h"
#include "test_support.h"

namespace vkp::test {

using ref::ParamMap;
using ref::Values;

// Overwrites every parameter of eager graph `g` with U(lo, hi) values (norm weights and biases too, so that their
// paths are exercised) and returns them by name.
inline ParamMap randomize_parameters(Graph& g, uint64_t seed, double lo = -0.6, double hi = 0.6) {
  ParamMap params;
  for (Tensor t : g.parameter_tensors()) {
    std::vector<float> v = random_floats(size_t(t.numel()), seed++, lo, hi);
    g.write(t, v);
    params[t.name()] = to_double(v);
  }
  return params;
}

// max |got - want| / (1 + |want|), and where.
inline double max_relative_error(const std::vector<float>& got, const Values& want, size_t* at = nullptr) {
  EXPECT_EQ(got.size(), want.size());
  double worst = 0;
  for (size_t i = 0; i < std::min(got.size(), want.size()); ++i) {
    double e = std::isfinite(got[i]) ? std::abs(got[i] - want[i]) / (1.0 + std::abs(want[i])) : INFINITY;
    if (e > worst) {
      worst = e;
      if (at) *at = i;
    }
  }
  return worst;
}

// Central differences of `objective` with respect to every element of `x`, which it must read; x is perturbed
// in place and restored.
inline Values finite_differences(Values& x, const std::function<double()>& objective, double step = 1e-6) {
  Values grad(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    double keep = x[i];
    x[i] = keep + step;
    double up = objective();
    x[i] = keep - step;
    double down = objective();
    x[i] = keep;
    grad[i] = (up - down) / (2 * step);
  }
  return grad;
}

// sum(out * w): the scalar whose gradient backward_from(y, w) computes.
inline double weighted_sum(const Values& out, const std::vector<float>& w) {
  double s = 0;
  for (size_t i = 0; i < out.size(); ++i) s += out[i] * double(w[i]);
  return s;
}

// The device's gradient of `t` against finite differences of the reference objective over `values`.
inline void expect_gradient(Graph& g, Tensor t, Values& values, const std::function<double()>& objective,
                            const std::string& what, double tolerance = 2e-3) {
  SCOPED_TRACE(what);
  Tensor gt = g.grad(t);
  ASSERT_TRUE(gt.valid()) << what << " got no gradient";
  Values want = finite_differences(values, objective);
  std::vector<float> got = g.read(gt);
  size_t at = 0;
  double e = max_relative_error(got, want, &at);
  EXPECT_LE(e, tolerance) << what << " element " << at << ": got " << got[at] << " want " << want[at];
}

}  // namespace vkp::test
