// The synthetic RGB-D labeling sequence (synth_rgbd_sequence.h).
#include "label/synth_rgbd_sequence.h"

#include <algorithm>
#include <cmath>

#include "data/bop.h"
#include "data/synth.h"
#include "data/synth_objects.h"
#include "data/synth_textures.h"
#include "label/features.h"
#include "render/renderer.h"
#include "runtime/error.h"
#include "runtime/random.h"

namespace vkp::label {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTableSideMm = 1000;
constexpr int kTexturePx = 2048;

// The table top: a square in the world's z = 0 plane (z up), split into a grid so no triangle covers a large part
// of the image. u runs with x and v with y, so the texture reads unmirrored from above.
Mesh table_mesh(Texture texture) {
  Mesh m;
  m.name = "table";
  constexpr int kCells = 8;
  for (int j = 0; j <= kCells; ++j)
    for (int i = 0; i <= kCells; ++i) {
      const float u = float(i) / kCells, v = float(j) / kCells;
      m.positions.insert(m.positions.end(), {float((u - 0.5) * kTableSideMm), float((v - 0.5) * kTableSideMm), 0.f});
      m.normals.insert(m.normals.end(), {0.f, 0.f, 1.f});
      m.uvs.insert(m.uvs.end(), {u, v});
    }
  for (int j = 0; j < kCells; ++j)
    for (int i = 0; i < kCells; ++i) {
      const uint32_t a = uint32_t(j * (kCells + 1) + i), b = a + 1, c = a + kCells + 1, d = c + 1;
      m.indices.insert(m.indices.end(), {a, b, d, a, d, c});
    }
  m.texture = std::move(texture);
  return m;
}

// Clutter (for SIFT) with a 4 x 4 grid of markers 150 mm wide, 250 mm apart, ids 0..15.
Texture table_texture(Rng& rng) {
  data::ImageU8 image = synth::background_image(kTexturePx, kTexturePx, rng);
  const double px_per_mm = kTexturePx / kTableSideMm;
  const int side = int(150 * px_per_mm);
  for (int row = 0; row < 4; ++row)
    for (int col = 0; col < 4; ++col) {
      const data::ImageU8 marker = marker_image(row * 4 + col, side);
      // Marker centres at -375, -125, 125, 375 mm; texture row 0 is the table's far (+y) edge.
      const int x0 = int((kTableSideMm / 2 - 375 + 250 * col) * px_per_mm) - side / 2;
      const int y0 = int((kTableSideMm / 2 - 375 + 250 * row) * px_per_mm) - side / 2;
      for (int y = 0; y < side; ++y)
        for (int x = 0; x < side; ++x)
          for (int c = 0; c < 3; ++c) image.at(x0 + x, y0 + y, c) = marker.at(x, y);
    }
  return synth::to_texture(image);
}

// OpenCV camera axes looking from `eye` at `target`, the world's z up; `roll_rad` about the viewing direction.
Eigen::Isometry3d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, double roll_rad) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
  world_from_camera.linear() << x, y, z;
  world_from_camera.linear() = world_from_camera.linear() * Eigen::AngleAxisd(roll_rad, Eigen::Vector3d::UnitZ());
  world_from_camera.translation() = eye;
  return world_from_camera;
}

}  // namespace

std::string rgbd_sequence_scene_dir(const std::string& out_dir, const RgbdSequenceConfig& config) {
  return bop::scene_dir(out_dir, config.split, 0);
}

void generate_rgbd_sequence(const std::string& out_dir, const RgbdSequenceConfig& c, std::shared_ptr<Device> device) {
  if (c.frames < 2) fail("synth rgbd-sequence: --frames {} must be at least 2", c.frames);
  if (c.obj_ids.empty()) fail("synth rgbd-sequence: no objects given (--objects)");
  Rng rng(c.seed, "synth_rgbd_sequence");
  std::vector<synth::SynthObject> objects;
  for (int id : c.obj_ids) objects.push_back(synth::make_object(id, c.seed));
  synth::write_models(out_dir, objects);

  const double sx = c.width / 640.0, sy = c.height / 480.0;
  const CameraIntrinsics k{c.fx * sx, c.fy * sy, (c.cx + 0.5) * sx - 0.5, (c.cy + 0.5) * sy - 0.5};
  RenderSettings settings;
  settings.items_per_image = int(objects.size()) + 1;
  settings.background = {0.5f, 0.5f, 0.5f};
  Renderer renderer(device, settings);
  for (const synth::SynthObject& o : objects) renderer.add_mesh(o.mesh);
  const int table = renderer.add_mesh(table_mesh(table_texture(rng)));

  // Objects standing on the table between the markers, turned at random about the vertical.
  const std::vector<Eigen::Vector2d> spots = {{0, 0}, {-250, 250}, {250, -250}, {250, 250}, {-250, -250}};
  if (objects.size() > spots.size()) fail("synth rgbd-sequence: at most {} objects", spots.size());
  std::vector<Eigen::Isometry3d> world_from_model;
  for (size_t i = 0; i < objects.size(); ++i) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::AngleAxisd(rng.uniform(0, 2 * kPi), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const double half_height_mm = 0.5 * objects[i].info.size_m.z() * 1e3;
    pose.translation() = Eigen::Vector3d(spots[i].x(), spots[i].y(), half_height_mm + 0.5);
    world_from_model.push_back(pose);
  }

  // The path: one to-and-fro swing of the orbit angle over the sequence, with slower wobbles of height, look-at
  // point and roll at frequencies of a hand-held camera (all smooth, drawn from the seed).
  const double start_deg = rng.uniform(0, 360);
  double wobble_phase[4];
  for (double& p : wobble_phase) p = rng.uniform(0, 2 * kPi);
  const double duration_s = c.frames / c.fps;
  auto camera_at = [&](double t_s) {
    const double s = t_s / duration_s;
    const double angle = (start_deg + c.arc_deg * std::sin(2 * kPi * s)) * kPi / 180;
    const double radius = c.orbit_radius_mm * (1 + 0.08 * std::sin(2 * kPi * 0.4 * t_s + wobble_phase[0]));
    const double height = c.camera_height_mm * (1 + 0.1 * std::sin(2 * kPi * 0.3 * t_s + wobble_phase[1]));
    const Eigen::Vector3d eye(radius * std::cos(angle), radius * std::sin(angle), height);
    const Eigen::Vector3d target(40 * std::sin(2 * kPi * 0.5 * t_s + wobble_phase[2]),
                                 40 * std::cos(2 * kPi * 0.35 * t_s + wobble_phase[3]), 0);
    return look_at(eye, target, 0.05 * std::sin(2 * kPi * 0.45 * t_s + wobble_phase[0]));
  };

  const std::string dir = rgbd_sequence_scene_dir(out_dir, c);
  bop::Scene scene;
  scene.dir = dir;
  constexpr int kBatch = 8;
  const size_t hw = size_t(c.width) * size_t(c.height);
  for (int first = 0; first < c.frames; first += kBatch) {
    std::vector<RenderItem> items;
    for (int b = 0; b < kBatch; ++b) {
      const int im_id = first + b;
      const Eigen::Isometry3d camera_from_world =
          im_id < c.frames ? camera_at(im_id / c.fps).inverse() : Eigen::Isometry3d::Identity();
      for (size_t i = 0; i <= objects.size(); ++i) {
        RenderItem item;
        item.intrinsics = k;
        item.mesh = im_id < c.frames ? (i < objects.size() ? int(i) : table) : -1;
        const Eigen::Isometry3d m2c =
            camera_from_world * (i < objects.size() ? world_from_model[i] : Eigen::Isometry3d::Identity());
        item.pose = synth::render_pose(m2c.linear(), m2c.translation());
        items.push_back(item);
        if (im_id < c.frames && i < objects.size())
          scene.gt[im_id].push_back({objects[i].obj_id, m2c.linear(), m2c.translation() * 1e-3});
      }
      if (im_id < c.frames) {
        bop::CameraInfo camera;
        camera.K << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1;
        camera.depth_scale = c.depth_scale;
        scene.camera[im_id] = camera;
      }
    }
    const std::vector<RenderedImage> images = renderer.render(items, c.width, c.height);
    for (int b = 0; b < kBatch && first + b < c.frames; ++b) {
      const int im_id = first + b;
      const RenderedImage& im = images[size_t(b)];
      data::ImageU8 rgb(c.width, c.height, 3);
      data::ImageF32 depth(c.width, c.height, 1);
      Rng noise(c.seed, "synth_rgbd_sequence_noise_" + std::to_string(im_id));
      for (size_t p = 0; p < hw; ++p) {
        for (size_t ch = 0; ch < 3; ++ch)
          rgb.pixels[3 * p + ch] = uint8_t(std::clamp(double(im.rgb[ch * hw + p]), 0.0, 1.0) * 255.0 + 0.5);
        const double z_m = double(im.depth[p]) * 1e-3;
        if (z_m > 0) depth.pixels[p] = float(z_m + noise.normal() * c.depth_noise_mm_at_1m * 1e-3 * z_m * z_m);
      }
      bop::write_rgb(bop::rgb_path(dir, im_id), rgb);
      bop::write_depth(bop::depth_path(dir, im_id), depth, c.depth_scale);
    }
    const int written = std::min(first + kBatch, c.frames);
    if (c.progress && (written % 40 == 0 || written == c.frames))
      c.progress(fmt::format("synth rgbd-sequence: {}/{} frames", written, c.frames));
  }
  bop::write_scene_gt(dir + "/scene_gt.json", scene.gt);
  bop::write_scene_camera(dir + "/scene_camera.json", scene.camera);
  bop::write_scene_gt(dir + "/scene_gt_0.json", {{0, scene.gt.at(0)}});
}

}  // namespace vkp::label
