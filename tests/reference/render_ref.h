#pragma once
// A float64 CPU rasterizer with the renderer's conventions (OpenCV camera frame, pixel centres at integer
// coordinates, camera z as depth, near/far clipping per pixel) and its coverage rule (top-left on the
// orientation-corrected homogeneous edge functions), written from the definitions rather than from the shaders:
// a pixel belongs to a triangle when its ray hits the triangle in front of the camera, i.e. the ray point's
// barycentrics are all non-negative; ties on an edge go to the triangle for which it is a left or top edge.
// Shading follows RenderSettings' Phong model.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "render/mesh.h"

namespace vkp::ref {

struct RenderCamera {
  double fx, fy, cx, cy;  // of the rendered image (crop applied)
};

// The crop window's adjusted intrinsics: output pixel j's centre sits at x0 - 0.5 + (j + 0.5) * w / W.
inline RenderCamera crop_camera(RenderCamera k, double x0, double y0, double w, double h, int width, int height) {
  double sx = width / w, sy = height / h;
  return {k.fx * sx, k.fy * sy, (k.cx - x0 + 0.5) * sx - 0.5, (k.cy - y0 + 0.5) * sy - 0.5};
}

struct RenderOptions {
  double near_mm = 10, far_mm = 10000;
  bool cull_back = false;
  double ambient = 0.3, diffuse = 0.7, specular = 0.15, shininess = 20;
  std::array<double, 3> background = {0, 0, 0}, default_color = {0.8, 0.8, 0.8};
  // Per-vertex r g b in float64 in place of mesh.colors (finite differences of the colours need more than float's
  // precision), or null.
  const std::vector<double>* colors = nullptr;
};

struct RenderImage {
  int width = 0, height = 0;
  std::vector<double> depth;              // 0 where empty
  std::vector<int64_t> triangle;          // -1 where empty
  std::vector<double> rgb, xyz, normals;  // planar
  std::vector<int> coverage;              // how many triangles claim each pixel (depth ignored)
  double mask_fraction() const {
    return double(std::count_if(triangle.begin(), triangle.end(), [](int64_t t) { return t >= 0; })) / triangle.size();
  }
};

using Vec3 = std::array<double, 3>;
inline Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

struct RefTriangle {
  Vec3 e[3];
  Vec3 z;
  bool valid = false;
  int x0 = 0, y0 = 0, x1 = -1, y1 = -1;
};

// pose: R row-major then t; p = K (R X + t) in homogeneous pixel coordinates.
inline Vec3 project(const std::array<double, 12>& pose, const RenderCamera& k, const float* x) {
  Vec3 c;
  for (int r = 0; r < 3; ++r)
    c[size_t(r)] = pose[size_t(4 * r)] * x[0] + pose[size_t(4 * r + 1)] * x[1] + pose[size_t(4 * r + 2)] * x[2] +
                   pose[size_t(4 * r + 3)];
  return {k.fx * c[0] + k.cx * c[2], k.fy * c[1] + k.cy * c[2], c[2]};
}

inline RefTriangle setup_triangle(const Vec3 p[3], int width, int height, const RenderOptions& o) {
  RefTriangle t;
  double zmin = std::min({p[0][2], p[1][2], p[2][2]}), zmax = std::max({p[0][2], p[1][2], p[2][2]});
  if (zmax < o.near_mm || zmin > o.far_mm) return t;
  double det = dot(p[0], cross(p[1], p[2]));
  if (det == 0 || (o.cull_back && det > 0)) return t;
  double s = det > 0 ? 1 : -1;
  for (int i = 0; i < 3; ++i) {
    Vec3 c = cross(p[(i + 1) % 3], p[(i + 2) % 3]);
    for (int a = 0; a < 3; ++a) t.e[i][size_t(a)] = s * c[size_t(a)];
    t.z[size_t(i)] = p[i][2];
  }
  // Pixel box of the triangle clipped at the near plane.
  double lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
  auto extend = [&](const Vec3& q, double z) {
    for (int a = 0; a < 2; ++a) lo[a] = std::min(lo[a], q[size_t(a)] / z), hi[a] = std::max(hi[a], q[size_t(a)] / z);
  };
  for (int i = 0; i < 3; ++i) {
    const Vec3 &a = p[i], &b = p[(i + 1) % 3];
    if (a[2] >= o.near_mm) extend(a, a[2]);
    if ((a[2] < o.near_mm) != (b[2] < o.near_mm)) {
      double f = (o.near_mm - a[2]) / (b[2] - a[2]);
      extend({a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), o.near_mm}, o.near_mm);
    }
  }
  t.x0 = int(std::max(0.0, std::ceil(std::max(lo[0], -1.0) - 1e-9)));
  t.y0 = int(std::max(0.0, std::ceil(std::max(lo[1], -1.0) - 1e-9)));
  t.x1 = int(std::min(width - 1.0, std::floor(std::min(hi[0], double(width)) + 1e-9)));
  t.y1 = int(std::min(height - 1.0, std::floor(std::min(hi[1], double(height)) + 1e-9)));
  t.valid = true;
  return t;
}

inline bool top_left(const Vec3& e) { return e[0] > 0 || (e[0] == 0 && e[1] > 0); }

// Barycentrics and depth of pixel (x, y) when the triangle claims it.
inline bool covers(const RefTriangle& t, double x, double y, const RenderOptions& o, Vec3& w, double& depth) {
  Vec3 q = {x, y, 1};
  double e[3];
  for (int i = 0; i < 3; ++i) {
    e[i] = dot(t.e[i], q);
    if (e[i] < 0 || (e[i] == 0 && !top_left(t.e[i]))) return false;
  }
  double den = e[0] + e[1] + e[2];
  if (!(den > 0)) return false;
  for (int i = 0; i < 3; ++i) w[size_t(i)] = e[i] / den;
  depth = w[0] * t.z[0] + w[1] * t.z[1] + w[2] * t.z[2];
  return depth >= o.near_mm && depth <= o.far_mm;
}

inline std::array<double, 3> sample_texture(const Texture& tex, double u, double v) {
  double fx = (u - std::floor(u)) * tex.width - 0.5, fy = (1.0 - (v - std::floor(v))) * tex.height - 0.5;
  int x0 = int(std::floor(fx)), y0 = int(std::floor(fy));
  double ax = fx - x0, ay = fy - y0;
  auto texel = [&](int x, int y) {
    x = ((x % tex.width) + tex.width) % tex.width;
    y = ((y % tex.height) + tex.height) % tex.height;
    uint32_t c = tex.rgba[size_t(y) * size_t(tex.width) + size_t(x)];
    return std::array<double, 3>{(c & 255) / 255.0, ((c >> 8) & 255) / 255.0, ((c >> 16) & 255) / 255.0};
  };
  std::array<double, 3> out;
  for (int c = 0; c < 3; ++c) {
    double top = texel(x0, y0)[size_t(c)] * (1 - ax) + texel(x0 + 1, y0)[size_t(c)] * ax;
    double bottom = texel(x0, y0 + 1)[size_t(c)] * (1 - ax) + texel(x0 + 1, y0 + 1)[size_t(c)] * ax;
    out[size_t(c)] = top * (1 - ay) + bottom * ay;
  }
  return out;
}

// Calls fn(triangle, pixel index, barycentrics, depth) for every pixel each triangle of `mesh` at `pose` covers.
template <typename Fn>
void for_each_covered(const Mesh& mesh, const std::array<double, 12>& pose, const RenderCamera& k, int width,
                      int height, const RenderOptions& o, Fn&& fn) {
  for (size_t tri = 0; tri < mesh.triangle_count(); ++tri) {
    Vec3 p[3];
    for (int i = 0; i < 3; ++i) p[i] = project(pose, k, &mesh.positions[3 * mesh.indices[3 * tri + size_t(i)]]);
    RefTriangle t = setup_triangle(p, width, height, o);
    if (!t.valid) continue;
    for (int y = t.y0; y <= t.y1; ++y)
      for (int x = t.x0; x <= t.x1; ++x) {
        Vec3 w;
        double z;
        if (covers(t, x, y, o, w, z)) fn(tri, size_t(y) * size_t(width) + size_t(x), w, z);
      }
  }
}

inline RenderImage render(const Mesh& mesh, const std::array<double, 12>& pose, const RenderCamera& k, int width,
                          int height, const RenderOptions& o = {}) {
  RenderImage im;
  im.width = width;
  im.height = height;
  const size_t hw = size_t(width) * size_t(height);
  im.depth.assign(hw, std::numeric_limits<double>::infinity());
  im.triangle.assign(hw, -1);
  im.coverage.assign(hw, 0);
  std::vector<Vec3> bary(hw);
  for_each_covered(mesh, pose, k, width, height, o, [&](size_t tri, size_t i, const Vec3& w, double z) {
    im.coverage[i]++;
    if (z < im.depth[i] || (z == im.depth[i] && int64_t(tri) < im.triangle[i])) {
      im.depth[i] = z;
      im.triangle[i] = int64_t(tri);
      bary[i] = w;
    }
  });
  im.rgb.assign(3 * hw, 0);
  im.xyz.assign(3 * hw, 0);
  im.normals.assign(3 * hw, 0);
  for (size_t i = 0; i < hw; ++i) {
    if (im.triangle[i] < 0) {
      im.depth[i] = 0;
      for (int c = 0; c < 3; ++c) im.rgb[size_t(c) * hw + i] = o.background[size_t(c)];
      continue;
    }
    const uint32_t* idx = &mesh.indices[3 * size_t(im.triangle[i])];
    const Vec3& w = bary[i];
    auto interp = [&](const auto& attr, int stride, int c) {
      double v = 0;
      for (int j = 0; j < 3; ++j) v += w[size_t(j)] * attr[size_t(stride) * idx[j] + size_t(c)];
      return v;
    };
    Vec3 obj = {interp(mesh.positions, 3, 0), interp(mesh.positions, 3, 1), interp(mesh.positions, 3, 2)};
    Vec3 n;
    if (!mesh.normals.empty()) {
      n = {interp(mesh.normals, 3, 0), interp(mesh.normals, 3, 1), interp(mesh.normals, 3, 2)};
    } else {
      const float *a = &mesh.positions[3 * idx[0]], *b = &mesh.positions[3 * idx[1]], *c = &mesh.positions[3 * idx[2]];
      n = cross({double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]},
                {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]});
    }
    Vec3 cam, nc;
    for (int r = 0; r < 3; ++r) {
      cam[size_t(r)] = pose[size_t(4 * r + 3)];
      nc[size_t(r)] = 0;
      for (int c = 0; c < 3; ++c) {
        cam[size_t(r)] += pose[size_t(4 * r + c)] * obj[size_t(c)];
        nc[size_t(r)] += pose[size_t(4 * r + c)] * n[size_t(c)];
      }
    }
    double len = std::sqrt(dot(nc, nc));
    nc = len > 0 ? Vec3{nc[0] / len, nc[1] / len, nc[2] / len} : Vec3{0, 0, -1};
    if (dot(nc, cam) > 0) nc = {-nc[0], -nc[1], -nc[2]};
    std::array<double, 3> albedo = o.default_color;
    if (o.colors)
      albedo = {interp(*o.colors, 3, 0), interp(*o.colors, 3, 1), interp(*o.colors, 3, 2)};
    else if (!mesh.colors.empty())
      albedo = {interp(mesh.colors, 3, 0), interp(mesh.colors, 3, 1), interp(mesh.colors, 3, 2)};
    if (!mesh.texture.empty()) albedo = sample_texture(mesh.texture, interp(mesh.uvs, 2, 0), interp(mesh.uvs, 2, 1));
    double cam_len = std::sqrt(dot(cam, cam));
    double ndl = std::max(0.0, -dot(nc, cam) / cam_len);
    double rdv = std::max(0.0, 2 * ndl * ndl - 1);
    double highlight = ndl > 0 ? std::pow(rdv, o.shininess) : 0.0;
    for (int c = 0; c < 3; ++c) {
      im.rgb[size_t(c) * hw + i] =
          std::clamp(albedo[size_t(c)] * (o.ambient + o.diffuse * ndl) + o.specular * highlight, 0.0, 1.0);
      im.xyz[size_t(c) * hw + i] = obj[size_t(c)];
      im.normals[size_t(c) * hw + i] = nc[size_t(c)];
    }
  }
  return im;
}

}  // namespace vkp::ref
