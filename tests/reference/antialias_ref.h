#pragma once
// Float64 reference for the differentiable render node: several items drawn into one image (nearest surface
// wins), the depth and object coordinates seen at each pixel, and the silhouette antialiasing of the mask
// (Laine et al. 2020's analytic antialiasing, as docs/differentiable-rendering.md states it), written from that
// statement: for neighbouring pixels showing different triangles, the triangle nearer the camera at the pair's
// midpoint is the front one; the segment from its pixel to the other leaves it through one edge, which counts
// unless the other pixel shows the triangle of the same mesh across that edge, and when it is steeper than 45 degrees
// for a horizontal pair (flatter for a vertical one); with the crossing at t from the front pixel, the other
// pixel's value moves by t - 1/2 towards the front's when t > 1/2, else the front pixel's by 1/2 - t towards the
// other's.
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "reference/render_ref.h"

namespace vkp::ref {

struct SceneItem {
  const Mesh* mesh = nullptr;  // nullptr: an empty slot
  std::array<double, 12> pose{};
  RenderCamera k{};            // of the rendered image
};

struct ScenePixels {
  int width = 0, height = 0;
  std::vector<int> item;         // -1 where empty
  std::vector<int64_t> triangle;
  std::vector<double> depth;     // 0 where empty
  std::vector<double> xyz;       // planar, model frame of the item seen
  std::vector<double> mask;      // 1 where covered
};

inline Vec3 camera_point(const std::array<double, 12>& pose, const float* v) {
  Vec3 c;
  for (int r = 0; r < 3; ++r)
    c[size_t(r)] = pose[size_t(4 * r)] * v[0] + pose[size_t(4 * r + 1)] * v[1] + pose[size_t(4 * r + 2)] * v[2] +
                   pose[size_t(4 * r + 3)];
  return c;
}

// The items of one image; the nearest covering triangle wins (ties to the lower item, then triangle).
inline ScenePixels rasterize_scene(const std::vector<SceneItem>& items, int width, int height,
                                   const RenderOptions& o = {}) {
  ScenePixels s;
  s.width = width;
  s.height = height;
  const size_t hw = size_t(width) * size_t(height);
  s.item.assign(hw, -1);
  s.triangle.assign(hw, -1);
  s.depth.assign(hw, std::numeric_limits<double>::infinity());
  s.xyz.assign(3 * hw, 0);
  s.mask.assign(hw, 0);
  for (size_t b = 0; b < items.size(); ++b) {
    const SceneItem& it = items[b];
    if (!it.mesh) continue;
    const Mesh& mesh = *it.mesh;
    for_each_covered(mesh, it.pose, it.k, width, height, o, [&](size_t tri, size_t i, const Vec3& w, double z) {
      if (!(z < s.depth[i])) return;
      s.depth[i] = z;
      s.item[i] = int(b);
      s.triangle[i] = int64_t(tri);
      for (int c = 0; c < 3; ++c) {
        double v = 0;
        for (int j = 0; j < 3; ++j) v += w[size_t(j)] * mesh.positions[3 * mesh.indices[3 * tri + size_t(j)] + size_t(c)];
        s.xyz[size_t(c) * hw + i] = v;
      }
    });
  }
  for (size_t i = 0; i < hw; ++i) {
    if (s.item[i] < 0) s.depth[i] = 0;
    else s.mask[i] = 1;
  }
  return s;
}

// The triangle across edge e (corners e+1, e+2) of triangle t, matched by position; -1 unless exactly one.
inline int64_t neighbour_across(const Mesh& m, size_t t, int e) {
  auto same = [&](uint32_t a, uint32_t b) {
    for (int c = 0; c < 3; ++c)
      if (m.positions[3 * a + size_t(c)] != m.positions[3 * b + size_t(c)]) return false;
    return true;
  };
  uint32_t a = m.indices[3 * t + size_t((e + 1) % 3)], b = m.indices[3 * t + size_t((e + 2) % 3)];
  if (same(a, b)) return -1;
  int64_t found = -1;
  int count = 0;
  for (size_t u = 0; u < m.triangle_count(); ++u) {
    if (u == t) continue;
    bool has_a = false, has_b = false;
    for (int j = 0; j < 3; ++j) {
      has_a = has_a || same(m.indices[3 * u + size_t(j)], a);
      has_b = has_b || same(m.indices[3 * u + size_t(j)], b);
    }
    if (has_a && has_b) found = int64_t(u), ++count;
  }
  return count == 1 ? found : -1;
}

inline std::array<double, 2> screen_point(const RenderCamera& k, const Vec3& x) {
  return {k.fx * x[0] / x[2] + k.cx, k.fy * x[1] / x[2] + k.cy};
}

inline double cross2(std::array<double, 2> a, std::array<double, 2> b) { return a[0] * b[1] - a[1] * b[0]; }

// Planar `values` of `channels` channels (the mask, a colour image) of the scene, antialiased at silhouette edges.
inline std::vector<double> antialiased(const std::vector<SceneItem>& items, const ScenePixels& s,
                                       const std::vector<double>& values, int channels, const RenderOptions& o = {}) {
  const int W = s.width, H = s.height;
  const size_t hw = size_t(W) * size_t(H);
  std::vector<double> out = values;
  auto corners = [&](size_t pixel, Vec3 x[3]) {
    const SceneItem& it = items[size_t(s.item[pixel])];
    for (int j = 0; j < 3; ++j)
      x[j] = camera_point(it.pose, &it.mesh->positions[3 * it.mesh->indices[3 * size_t(s.triangle[pixel]) + size_t(j)]]);
  };
  auto plane_depth = [&](size_t pixel, double mx, double my) {
    Vec3 x[3];
    corners(pixel, x);
    const RenderCamera& k = items[size_t(s.item[pixel])].k;
    Vec3 r = {(mx - k.cx) / k.fx, (my - k.cy) / k.fy, 1};
    Vec3 n = cross({x[1][0] - x[0][0], x[1][1] - x[0][1], x[1][2] - x[0][2]},
                   {x[2][0] - x[0][0], x[2][1] - x[0][1], x[2][2] - x[0][2]});
    double d = dot(n, r);
    return d != 0 ? dot(n, x[0]) / d : 0.0;
  };
  auto pair = [&](size_t p, size_t q, bool horizontal) {
    bool same = s.item[p] == s.item[q] && s.triangle[p] == s.triangle[q];
    if (same) return;
    bool front_q = s.item[p] < 0;
    if (s.item[p] >= 0 && s.item[q] >= 0) {
      double mx = (double(p % size_t(W)) + double(q % size_t(W))) / 2, my = (double(p / size_t(W)) + double(q / size_t(W))) / 2;
      double zp = plane_depth(p, mx, my), zq = plane_depth(q, mx, my);
      front_q = zq > 0 && (zq < zp || !(zp > 0));
    }
    size_t f = front_q ? q : p, other = front_q ? p : q;
    const SceneItem& it = items[size_t(s.item[f])];
    Vec3 x[3];
    corners(f, x);
    if (std::min({x[0][2], x[1][2], x[2][2]}) < o.near_mm) return;
    std::array<double, 2> u[3] = {screen_point(it.k, x[0]), screen_point(it.k, x[1]), screen_point(it.k, x[2])};
    double area = cross2({u[1][0] - u[0][0], u[1][1] - u[0][1]}, {u[2][0] - u[0][0], u[2][1] - u[0][1]});
    if (area == 0) return;
    double orient = area > 0 ? 1 : -1;
    std::array<double, 2> fp = {double(f % size_t(W)), double(f / size_t(W))};
    std::array<double, 2> op = {double(other % size_t(W)), double(other / size_t(W))};
    double best = 2;
    int edge = -1;
    for (int e = 0; e < 3; ++e) {
      auto a = u[(e + 1) % 3], b = u[(e + 2) % 3];
      std::array<double, 2> d = {b[0] - a[0], b[1] - a[1]};
      double ef = orient * cross2(d, {fp[0] - a[0], fp[1] - a[1]}), eo = orient * cross2(d, {op[0] - a[0], op[1] - a[1]});
      if (eo < 0 && ef >= 0 && ef / (ef - eo) < best) best = ef / (ef - eo), edge = e;
    }
    if (edge < 0) return;
    std::array<double, 2> d = {u[(edge + 2) % 3][0] - u[(edge + 1) % 3][0], u[(edge + 2) % 3][1] - u[(edge + 1) % 3][1]};
    if (horizontal ? std::abs(d[1]) < std::abs(d[0]) : std::abs(d[0]) <= std::abs(d[1])) return;
    int64_t nb = neighbour_across(*it.mesh, size_t(s.triangle[f]), edge);
    if (nb >= 0 && s.item[other] == s.item[f] && s.triangle[other] == nb) return;
    size_t moved = best > 0.5 ? other : f, towards = best > 0.5 ? f : other;
    double w = best > 0.5 ? best - 0.5 : 0.5 - best;
    for (size_t c = 0; c < size_t(channels); ++c)
      out[c * hw + moved] += w * (values[c * hw + towards] - values[c * hw + moved]);
  };
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      size_t i = size_t(y) * size_t(W) + size_t(x);
      if (x + 1 < W) pair(i, i + 1, true);
      if (y + 1 < H) pair(i, i + size_t(W), false);
    }
  return out;
}

inline std::vector<double> antialiased_mask(const std::vector<SceneItem>& items, const ScenePixels& s,
                                            const RenderOptions& o = {}) {
  return antialiased(items, s, s.mask, 1, o);
}

}  // namespace vkp::ref
