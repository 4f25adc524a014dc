#pragma once
// Shared by the renderer tests: poses, reference comparison, settings mirrored into the float64 reference.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "reference/render_ref.h"
#include "render/renderer.h"

namespace vkp::test {

// Rodrigues: rotation by |axis_angle| radians about axis_angle, row-major.
inline std::array<double, 9> rotation(std::array<double, 3> axis_angle) {
  double th = std::sqrt(axis_angle[0] * axis_angle[0] + axis_angle[1] * axis_angle[1] + axis_angle[2] * axis_angle[2]);
  if (th == 0) return {1, 0, 0, 0, 1, 0, 0, 0, 1};
  double x = axis_angle[0] / th, y = axis_angle[1] / th, z = axis_angle[2] / th, c = std::cos(th), s = std::sin(th),
         C = 1 - c;
  return {c + x * x * C,     x * y * C - z * s, x * z * C + y * s, y * x * C + z * s, c + y * y * C,
          y * z * C - x * s, z * x * C - y * s, z * y * C + x * s, c + z * z * C};
}

inline ref::RenderOptions reference_options(const RenderSettings& s) {
  ref::RenderOptions o;
  o.near_mm = s.near_mm;
  o.far_mm = s.far_mm;
  o.cull_back = s.cull_back_faces;
  o.ambient = s.ambient;
  o.diffuse = s.diffuse;
  o.specular = s.specular;
  o.shininess = s.shininess;
  for (int c = 0; c < 3; ++c)
    o.background[size_t(c)] = s.background[size_t(c)], o.default_color[size_t(c)] = s.default_color[size_t(c)];
  return o;
}

inline ref::RenderCamera item_camera(const RenderItem& item, int width, int height) {
  ref::RenderCamera k{item.intrinsics.fx, item.intrinsics.fy, item.intrinsics.cx, item.intrinsics.cy};
  if (item.crop)
    k = ref::crop_camera(k, item.crop->x0, item.crop->y0, item.crop->width, item.crop->height, width, height);
  return k;
}

struct Comparison {
  size_t pixels = 0, mask_mismatch = 0, common = 0;
  double max_depth_rel = 0;
  size_t rgb_off = 0, xyz_off = 0;  // common pixels off by more than the tolerances below
  double mask_mismatch_fraction() const { return double(mask_mismatch) / double(pixels); }
};

// Device image vs float64 reference. rgb within 2e-3 and xyz within xyz_tol_mm count as agreeing.
inline Comparison compare(const RenderedImage& got, const ref::RenderImage& want, double xyz_tol_mm = 0.05) {
  Comparison c;
  size_t hw = size_t(got.width) * size_t(got.height);
  c.pixels = hw;
  for (size_t i = 0; i < hw; ++i) {
    bool g = got.mask[i] > 0.5f, w = want.triangle[i] >= 0;
    if (g != w) {
      ++c.mask_mismatch;
      continue;
    }
    if (!g) continue;
    ++c.common;
    c.max_depth_rel = std::max(c.max_depth_rel, std::abs(got.depth[i] - want.depth[i]) / want.depth[i]);
    bool rgb_ok = true, xyz_ok = true;
    for (size_t ch = 0; ch < 3; ++ch) {
      rgb_ok = rgb_ok && std::abs(got.rgb[ch * hw + i] - want.rgb[ch * hw + i]) <= 2e-3;
      xyz_ok = xyz_ok && std::abs(got.xyz[ch * hw + i] - want.xyz[ch * hw + i]) <= xyz_tol_mm;
    }
    c.rgb_off += !rgb_ok;
    c.xyz_off += !xyz_ok;
  }
  return c;
}

inline std::string describe(const Comparison& c) {
  return "pixels " + std::to_string(c.pixels) + ", mask mismatches " + std::to_string(c.mask_mismatch) + ", common " +
         std::to_string(c.common) + ", max depth rel " + std::to_string(c.max_depth_rel) + ", rgb off " +
         std::to_string(c.rgb_off) + ", xyz off " + std::to_string(c.xyz_off);
}

}  // namespace vkp::test
