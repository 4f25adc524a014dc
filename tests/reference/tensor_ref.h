#pragma once
// Float64 CPU references shared by the op tests: row-major indexing and numpy broadcasting.
#include <cmath>
#include <functional>
#include <vector>

#include "runtime/tensor.h"

namespace vkp::ref {

using Values = std::vector<double>;

inline std::vector<int64_t> strides_of(const Shape& s) {
  std::vector<int64_t> st(s.size(), 1);
  for (size_t d = s.size(); d-- > 1;) st[d - 1] = st[d] * s[d];
  return st;
}

inline Shape broadcast(const Shape& a, const Shape& b) {
  Shape out(std::max(a.size(), b.size()));
  for (size_t i = 0; i < out.size(); ++i) {
    int64_t da = i < out.size() - a.size() ? 1 : a[i - (out.size() - a.size())];
    int64_t db = i < out.size() - b.size() ? 1 : b[i - (out.size() - b.size())];
    out[i] = std::max(da, db);
  }
  return out;
}

// Element of `v` (shape `s`) seen at coordinate `coord` of the broadcast output shape.
inline double at_broadcast(const Values& v, const Shape& s, const std::vector<int64_t>& coord) {
  size_t lead = coord.size() - s.size();
  int64_t idx = 0, stride = 1;
  for (size_t d = s.size(); d-- > 0;) {
    int64_t c = s[d] == 1 ? 0 : coord[d + lead];
    idx += c * stride;
    stride *= s[d];
  }
  return v[size_t(idx)];
}

inline std::vector<int64_t> coord_of(int64_t i, const Shape& s) {
  std::vector<int64_t> c(s.size());
  for (size_t d = s.size(); d-- > 0;) {
    c[d] = i % s[d];
    i /= s[d];
  }
  return c;
}

inline Values binary(const Values& a, const Shape& sa, const Values& b, const Shape& sb,
                     const std::function<double(double, double)>& f) {
  Shape out = broadcast(sa, sb);
  Values y(size_t(numel(out)));
  for (int64_t i = 0; i < numel(out); ++i) {
    auto c = coord_of(i, out);
    y[size_t(i)] = f(at_broadcast(a, sa, c), at_broadcast(b, sb, c));
  }
  return y;
}

// Sum over `axes` of `x` (shape s), keepdim layout.
inline Values sum_axes(const Values& x, const Shape& s, const std::vector<int>& axes, double scale = 1.0) {
  Shape out = s;
  for (int a : axes) out[size_t(a)] = 1;
  Values y(size_t(numel(out)), 0.0);
  auto ost = strides_of(out);
  for (int64_t i = 0; i < numel(s); ++i) {
    auto c = coord_of(i, s);
    int64_t o = 0;
    for (size_t d = 0; d < s.size(); ++d) o += (out[d] == 1 ? 0 : c[d]) * ost[d];
    y[size_t(o)] += x[size_t(i)];
  }
  for (double& v : y) v *= scale;
  return y;
}

}  // namespace vkp::ref
