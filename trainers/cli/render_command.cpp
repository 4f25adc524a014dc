// `vkpose render MESH --pose ... --K ... --out DIR`: one view of a mesh as PNGs (RGB, coloured depth, 16-bit depth
// in mm, mask, and the object's contour over a background image).
#include <CLI/CLI.hpp>
#include <cmath>
#include <filesystem>

#include "render/image_io.h"
#include "render/mesh.h"
#include "render/renderer.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/option_checks.h"

namespace vkp::cli {

namespace {

struct RenderCommandOptions {
  std::string mesh, out_dir, background, size = "640x480", device;
  std::vector<double> pose, intrinsics, crop;
  float near_mm = 10, far_mm = 10000;
  bool cull = false;
};

// 12 values: R row-major then t (mm); 6 values: axis-angle (radians) then t (mm).
std::array<double, 12> parse_pose(const std::vector<double>& v) {
  if (v.size() == 12) {
    std::array<double, 12> p;
    std::copy(v.begin(), v.end(), p.begin());
    return make_pose({p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]}, {p[9], p[10], p[11]});
  }
  if (v.size() != 6)
    fail("--pose takes 12 values (R row-major, t in mm) or 6 (axis-angle in radians, t in mm), got {}", v.size());
  double th = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  std::array<double, 9> r = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  if (th > 0) {
    double x = v[0] / th, y = v[1] / th, z = v[2] / th, c = std::cos(th), s = std::sin(th), C = 1 - c;
    r = {c + x * x * C,     x * y * C - z * s, x * z * C + y * s, y * x * C + z * s, c + y * y * C,
         y * z * C - x * s, z * x * C - y * s, z * y * C + x * s, c + z * z * C};
  }
  return make_pose(r, {v[3], v[4], v[5]});
}

void run_render(const RenderCommandOptions& o) {
  int width = 0, height = 0;
  if (std::sscanf(o.size.c_str(), "%dx%d", &width, &height) != 2) fail("--size '{}' is not WIDTHxHEIGHT", o.size);
  CameraIntrinsics k;
  if (o.intrinsics.size() == 4)
    k = {o.intrinsics[0], o.intrinsics[1], o.intrinsics[2], o.intrinsics[3]};
  else if (o.intrinsics.size() == 9)
    k = {o.intrinsics[0], o.intrinsics[4], o.intrinsics[2], o.intrinsics[5]};
  else
    fail("--K takes 4 values (fx fy cx cy) or 9 (the 3x3 matrix row-major), got {}", o.intrinsics.size());
  RenderItem item;
  item.pose = parse_pose(o.pose);
  item.intrinsics = k;
  if (!o.crop.empty()) {
    if (o.crop.size() != 4) fail("--crop takes 4 values (x0 y0 width height), got {}", o.crop.size());
    item.crop = CropWindow{o.crop[0], o.crop[1], o.crop[2], o.crop[3]};
  }
  auto device = Device::open({.selector = o.device});
  RenderSettings settings;
  settings.near_mm = o.near_mm;
  settings.far_mm = o.far_mm;
  settings.cull_back_faces = o.cull;
  Renderer renderer(device, settings);
  Mesh mesh = load_mesh(o.mesh);
  fmt::print("mesh: {} ({} vertices, {} triangles{}{}{})\n", o.mesh, mesh.vertex_count(), mesh.triangle_count(),
             mesh.normals.empty() ? "" : ", normals", mesh.colors.empty() ? "" : ", vertex colours",
             mesh.texture.empty() ? "" : fmt::format(", texture {}x{}", mesh.texture.width, mesh.texture.height));
  renderer.add_mesh(std::move(mesh));
  RenderedImage im = renderer.render({item}, width, height)[0];

  std::filesystem::create_directories(o.out_dir);
  auto file = [&](const char* name) { return (std::filesystem::path(o.out_dir) / name).string(); };
  RgbImage rgb = planar_to_rgb8(im.rgb, width, height);
  write_png(file("rgb.png"), rgb);
  write_png(file("depth.png"), colorize_depth(im.depth, width, height));
  write_depth_png16(file("depth_mm.png"), im.depth, width, height);
  write_mask_png(file("mask.png"), im.mask, width, height);
  RgbImage background = o.background.empty() ? rgb : read_rgb_image(o.background);
  write_png(file("overlay.png"), contour_overlay(background, im.mask, width, height));

  size_t covered = 0;
  float lo = INFINITY, hi = 0;
  for (size_t i = 0; i < im.mask.size(); ++i)
    if (im.mask[i] > 0.5f) ++covered, lo = std::min(lo, im.depth[i]), hi = std::max(hi, im.depth[i]);
  fmt::print("device: {}\n", device->profile().name);
  if (covered)
    fmt::print("{}x{}: {} pixels covered, depth {:.1f} .. {:.1f} mm\n", width, height, covered, lo, hi);
  else
    fmt::print("{}x{}: the object is not in view\n", width, height);
  fmt::print("wrote rgb.png depth.png depth_mm.png mask.png overlay.png to {}\n", o.out_dir);
}

}  // namespace

void register_render(CLI::App& app) {
  auto* cmd = app.add_subcommand("render", "Render a mesh at a pose: RGB, depth, mask and contour overlay PNGs");
  static RenderCommandOptions o;
  cmd->add_option("mesh", o.mesh, "Mesh file (PLY, OBJ, ...; BOP models are in mm)")->required();
  cmd->add_option("--pose", o.pose, "Model->camera pose: 12 values R (row-major) t (mm), or 6: axis-angle t (mm)")
      ->required()
      ->delimiter(',')
      ->check(finite_number());
  cmd->add_option("--K", o.intrinsics, "Intrinsics: fx fy cx cy, or the 3x3 matrix row-major")
      ->required()
      ->delimiter(',')
      ->check(finite_number());
  cmd->add_option("--out", o.out_dir, "Output directory")->required()->check(output_dir());
  cmd->add_option("--size", o.size, "Output size WIDTHxHEIGHT")->capture_default_str();
  cmd->add_option("--crop", o.crop, "Render this window x0 y0 width height (full-image pixels) zoomed to --size")
      ->delimiter(',')
      ->check(finite_number());
  cmd->add_option("--background", o.background, "Image for the contour overlay (default: the rendered RGB)");
  cmd->add_option("--near", o.near_mm, "Near plane (mm)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--far", o.far_mm, "Far plane (mm)")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_flag("--cull", o.cull, "Cull back faces (closed meshes only)");
  cmd->add_option("--device", o.device, "Device index or name substring");
  cmd->callback([] { run_render(o); });
}

}  // namespace vkp::cli
