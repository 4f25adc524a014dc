// Synthetic BOP scenes and tracking sequences (see synth.h).
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "data/bop.h"
#include "data/synth.h"
#include "data/synth_gt_info.h"
#include "data/synth_objects.h"
#include "data/synth_textures.h"
#include "render/renderer.h"
#include "runtime/error.h"

namespace vkp::synth {

namespace fs = std::filesystem;

Eigen::Matrix3d rotation_from_axis_angle(const Eigen::Vector3d& axis_angle) {
  const double angle = axis_angle.norm();
  if (angle == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, axis_angle / angle).toRotationMatrix();
}

std::array<double, 12> render_pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t_mm) {
  std::array<double, 9> r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[size_t(3 * i + j)] = R(i, j);
  return make_pose(r, {t_mm[0], t_mm[1], t_mm[2]});
}

namespace {

Eigen::Matrix3d random_rotation(Rng& rng) {
  Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  return q.normalized().toRotationMatrix();
}

// BopSynthConfig::max_rotation_deg: uniform over SO(3) at 180 (the same random numbers as random_rotation), else a
// random axis and an angle uniform in [0, max].
Eigen::Matrix3d random_rotation(Rng& rng, double max_rotation_deg) {
  if (max_rotation_deg >= 180) return random_rotation(rng);
  Eigen::Vector3d axis(rng.normal(), rng.normal(), rng.normal());
  if (axis.norm() < 1e-12) axis = Eigen::Vector3d::UnitZ();
  const double angle = rng.uniform(0, max_rotation_deg) * 3.141592653589793 / 180;
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

void write_camera_json(const std::string& out_dir, int width, int height, const CameraIntrinsics& k,
                       double depth_scale) {
  const nlohmann::json j = {{"cx", k.cx},    {"cy", k.cy}, {"depth_scale", depth_scale},
                            {"fx", k.fx},    {"fy", k.fy}, {"height", height},
                            {"width", width}};
  const std::string path = (fs::path(out_dir) / "camera.json").string();
  std::ofstream out(path);
  out << j.dump(2) << "\n";
  if (!out) fail("{}: write failed", path);
}

CameraIntrinsics scaled_intrinsics(double fx, double fy, double cx, double cy, int width, int height) {
  const double sx = width / 640.0, sy = height / 480.0;
  return {fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5};
}

Eigen::Matrix3d matrix_K(const CameraIntrinsics& k) {
  Eigen::Matrix3d K;
  K << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1;
  return K;
}

}  // namespace

std::array<int, 4> projected_box(const Mesh& mesh, const Eigen::Matrix3d& R, const Eigen::Vector3d& t_mm,
                                 const CameraIntrinsics& k) {
  double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    const Eigen::Vector3d p =
        R * Eigen::Vector3d(mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]) + t_mm;
    if (p.z() <= 0) continue;
    const double x = k.fx * p.x() / p.z() + k.cx, y = k.fy * p.y() / p.z() + k.cy;
    x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  }
  if (!std::isfinite(x0)) return {-1, -1, -1, -1};
  const int ix0 = int(std::floor(x0 + 0.5)), iy0 = int(std::floor(y0 + 0.5));
  const int ix1 = int(std::floor(x1 + 0.5)), iy1 = int(std::floor(y1 + 0.5));
  return {ix0, iy0, ix1 - ix0 + 1, iy1 - iy0 + 1};
}

namespace {

std::array<int, 4> mask_box(const data::ImageU8& mask) {
  int x0 = mask.width, y0 = mask.height, x1 = -1, y1 = -1;
  for (int y = 0; y < mask.height; ++y)
    for (int x = 0; x < mask.width; ++x)
      if (mask.at(x, y)) x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  if (x1 < 0) return {-1, -1, -1, -1};
  return {x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

struct Lighting {
  double gain = 1;
  std::array<double, 3> tint = {1, 1, 1};
};

Lighting random_lighting(Rng& rng) {
  Lighting l;
  l.gain = rng.uniform(0.7, 1.3);
  for (double& t : l.tint) t = rng.uniform(0.88, 1.12);
  return l;
}

// The rendered objects (planar RGB, where `covered`) lit by `light` over the background.
data::ImageU8 composite(const RenderedImage& im, const std::vector<bool>& covered, const data::ImageU8& background,
                        const Lighting& light) {
  const size_t hw = size_t(im.width) * size_t(im.height);
  data::ImageU8 out = background;
  for (size_t i = 0; i < hw; ++i) {
    if (!covered[i]) continue;
    for (size_t c = 0; c < 3; ++c) {
      const double v = double(im.rgb[c * hw + i]) * light.gain * light.tint[c];
      out.pixels[3 * i + c] = uint8_t(std::clamp(v, 0.0, 1.0) * 255.0 + 0.5);
    }
  }
  return out;
}

data::ImageF32 depth_metres(const RenderedImage& im) {
  data::ImageF32 d(im.width, im.height, 1);
  for (size_t i = 0; i < d.pixels.size(); ++i) d.pixels[i] = float(double(im.depth[i]) * 1e-3);
  return d;
}

data::ImageU8 mask_where(int width, int height, const std::function<bool(size_t)>& on) {
  data::ImageU8 m(width, height, 1);
  for (size_t i = 0; i < m.pixels.size(); ++i) m.pixels[i] = on(i) ? 255 : 0;
  return m;
}

}  // namespace

bop::GtInfo gt_info_of(const data::ImageU8& mask_all, const data::ImageU8& mask_visib,
                       const std::array<int, 4>& bbox_obj) {
  bop::GtInfo info;
  info.bbox_obj = bbox_obj;
  info.bbox_visib = mask_box(mask_visib);
  info.px_count_all = 0;
  info.px_count_visib = 0;
  for (size_t i = 0; i < mask_all.pixels.size(); ++i) {
    info.px_count_all += mask_all.pixels[i] != 0;
    info.px_count_visib += mask_visib.pixels[i] != 0;
  }
  info.px_count_valid = info.px_count_all;  // rendered depth exists wherever the object is
  info.visib_fract = info.px_count_all ? double(info.px_count_visib) / info.px_count_all : 0.0;
  return info;
}

namespace {

Eigen::Vector3d back_project(const CameraIntrinsics& k, double u, double v, double z) {
  return {(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z};
}

}  // namespace

void generate_bop(const std::string& out_dir, const BopSynthConfig& c, std::shared_ptr<Device> device) {
  if (c.width <= 0 || c.height <= 0) fail("synth bop: image size {}x{}", c.width, c.height);
  if (c.objects_per_image < 1) fail("synth bop: --objects-per-image {} must be at least 1", c.objects_per_image);
  const std::vector<SynthObject> objects = make_objects(c.seed, c.surface_pattern, c.obj_ids);
  write_models(out_dir, objects);
  const CameraIntrinsics k = scaled_intrinsics(c.fx, c.fy, c.cx, c.cy, c.width, c.height);
  write_camera_json(out_dir, c.width, c.height, k, c.depth_scale);
  const int per_image = std::min<int>(c.objects_per_image, int(objects.size()));

  RenderSettings scene_settings;
  scene_settings.items_per_image = per_image;
  scene_settings.instance_ids = true;
  Renderer scene_renderer(device, scene_settings);
  Renderer alone_renderer(device, RenderSettings{});
  for (const SynthObject& o : objects) scene_renderer.add_mesh(o.mesh), alone_renderer.add_mesh(o.mesh);

  Rng rng(c.seed, "synth_bop");
  size_t done = 0;
  const size_t total = c.splits.size() * size_t(c.scenes_per_split) * size_t(c.images_per_scene);
  for (const std::string& split : c.splits)
    for (int scene_id = 0; scene_id < c.scenes_per_split; ++scene_id) {
      const std::string dir = bop::scene_dir(out_dir, split, scene_id);
      bop::Scene scene;
      scene.dir = dir;
      for (int im_id = 0; im_id < c.images_per_scene; ++im_id) {
        // Which objects (distinct), where, and who occludes whom.
        std::vector<int> order(objects.size());
        for (size_t i = 0; i < order.size(); ++i) order[i] = int(i);
        for (size_t i = order.size() - 1; i > 0; --i) std::swap(order[i], order[size_t(rng.below(i + 1))]);
        std::vector<RenderItem> items;
        std::vector<bop::GtInstance> instances;
        std::vector<Eigen::Vector2d> centres_px;
        std::vector<double> depths;
        for (int slot = 0; slot < per_image; ++slot) {
          const SynthObject& o = objects[size_t(order[size_t(slot)])];
          const Eigen::Matrix3d R = random_rotation(rng, c.max_rotation_deg);
          double z = rng.uniform(c.z_min_mm, c.z_max_mm);
          Eigen::Vector2d uv(rng.uniform(0.2, 0.8) * c.width, rng.uniform(0.2, 0.8) * c.height);
          if (slot > 0 && rng.uniform() < c.occlusion_probability) {
            // In front of an earlier object, shifted by up to about its radius in the image.
            const size_t target = size_t(rng.below(uint64_t(slot)));
            const double target_z = depths[target];
            z = std::max(target_z - rng.uniform(120, 300), c.z_min_mm * 0.6);
            const double radius_px = k.fx * 0.5 * o.info.diameter_m * 1e3 / target_z;
            uv = centres_px[target] + Eigen::Vector2d(rng.uniform(-1, 1), rng.uniform(-1, 1)) * radius_px;
          }
          const Eigen::Vector3d t = back_project(k, uv.x(), uv.y(), z);
          centres_px.push_back(uv);
          depths.push_back(z);
          RenderItem item;
          item.mesh = order[size_t(slot)];
          item.pose = render_pose(R, t);
          item.intrinsics = k;
          items.push_back(item);
          instances.push_back({o.obj_id, R, t * 1e-3});
        }
        const data::ImageU8 background = background_image(c.width, c.height, rng);
        const Lighting light = random_lighting(rng);
        const RenderedImage scene_image = scene_renderer.render(items, c.width, c.height)[0];
        const std::vector<RenderedImage> alone = alone_renderer.render(items, c.width, c.height);

        const size_t hw = size_t(c.width) * size_t(c.height);
        std::vector<bool> covered(hw);
        for (size_t i = 0; i < hw; ++i) covered[i] = scene_image.instances[i] > 0;
        bop::write_rgb(bop::rgb_path(dir, im_id), composite(scene_image, covered, background, light));
        bop::write_depth(bop::depth_path(dir, im_id), depth_metres(scene_image), c.depth_scale);
        std::vector<bop::GtInfo> infos;
        for (int slot = 0; slot < per_image; ++slot) {
          const data::ImageU8 mask_all =
              mask_where(c.width, c.height, [&](size_t i) { return alone[size_t(slot)].mask[i] > 0.5f; });
          const data::ImageU8 mask_visib =
              mask_where(c.width, c.height, [&](size_t i) { return scene_image.instances[i] == slot + 1; });
          bop::write_mask(bop::mask_path(dir, im_id, slot), mask_all);
          bop::write_mask(bop::mask_visib_path(dir, im_id, slot), mask_visib);
          const SynthObject& o = objects[size_t(items[size_t(slot)].mesh)];
          infos.push_back(gt_info_of(
              mask_all, mask_visib,
              projected_box(o.mesh, instances[size_t(slot)].R_m2c, instances[size_t(slot)].t_m2c_m * 1e3, k)));
        }
        scene.gt[im_id] = instances;
        scene.gt_info[im_id] = infos;
        bop::CameraInfo cam;
        cam.K = matrix_K(k);
        cam.depth_scale = c.depth_scale;
        scene.camera[im_id] = cam;
        ++done;
        if (c.progress && (done % 10 == 0 || done == total))
          c.progress(fmt::format("synth bop: {}/{} images ({} scene {})", done, total, split, scene_id));
      }
      bop::write_scene(dir, scene);
    }
}

void generate_sequence(const std::string& out_dir, const SequenceSynthConfig& c, std::shared_ptr<Device> device) {
  if (c.frames < 1) fail("synth sequence: --frames {} must be at least 1", c.frames);
  if (c.obj_ids.empty()) fail("synth sequence: no objects given (--objects)");
  if (c.scenes_per_object < 1) fail("synth sequence: --scenes-per-object {} must be at least 1", c.scenes_per_object);
  const std::vector<SynthObject> objects = make_objects(c.seed, c.surface_pattern, c.obj_ids);
  write_models(out_dir, objects);
  const CameraIntrinsics k = scaled_intrinsics(c.fx, c.fy, c.cx, c.cy, c.width, c.height);
  write_camera_json(out_dir, c.width, c.height, k, c.depth_scale);
  Renderer renderer(device, RenderSettings{});
  for (const SynthObject& o : objects) renderer.add_mesh(o.mesh);
  constexpr size_t kBatch = 8;  // frames per render call (one compiled step for every call)
  const size_t hw = size_t(c.width) * size_t(c.height);

  for (size_t scene_index = 0; scene_index < objects.size() * size_t(c.scenes_per_object); ++scene_index) {
    const size_t s = scene_index / size_t(c.scenes_per_object), variant = scene_index % size_t(c.scenes_per_object);
    const SynthObject& o = objects[s];
    // Each scene of an object and split: its own trajectory, background and lighting (the seed also makes the
    // objects, which must stay the same across the splits of one dataset).
    Rng rng(c.seed, "synth_sequence_" + c.split + "_" + std::to_string(s) + "_" + std::to_string(variant));
    // The trajectory: x_cam = R(t) x + t(t), R(t) = exp(w(t)) R0 with w a sum of sinusoids per axis plus a steady
    // spin, t(t) sinusoids about (0, 0, z): smooth (C-infinity), different per scene.
    const Eigen::Matrix3d R0 = random_rotation(rng);
    Eigen::Vector3d spin, rot_amp, rot_freq, rot_phase, move_amp, move_freq, move_phase;
    for (int a = 0; a < 3; ++a) {
      spin[a] = rng.uniform(-0.4, 0.4);  // rad/s
      rot_amp[a] = rng.uniform(0.2, 0.6), rot_freq[a] = rng.uniform(0.1, 0.35), rot_phase[a] = rng.uniform(0, 6.283);
      move_freq[a] = rng.uniform(0.1, 0.3), move_phase[a] = rng.uniform(0, 6.283);
    }
    const double z = c.z_mm * rng.uniform(0.9, 1.1);
    move_amp << 0.25 * z * c.width / k.fx * 0.5, 0.25 * z * c.height / k.fy * 0.5, 0.2 * z;
    auto pose_at = [&](double t_s) {
      Eigen::Vector3d w = spin * t_s, p(0, 0, z);
      for (int a = 0; a < 3; ++a) {
        w[a] += rot_amp[a] * std::sin(6.283185307 * rot_freq[a] * t_s + rot_phase[a]);
        p[a] += move_amp[a] * std::sin(6.283185307 * move_freq[a] * t_s + move_phase[a]);
      }
      return std::make_pair(Eigen::Matrix3d(rotation_from_axis_angle(w) * R0), p);
    };
    const data::ImageU8 background = background_image(c.width, c.height, rng);
    const Lighting light = random_lighting(rng);
    const std::string dir = bop::scene_dir(out_dir, c.split, int(scene_index));
    bop::Scene scene;
    scene.dir = dir;
    for (int first = 0; first < c.frames; first += int(kBatch)) {
      std::vector<RenderItem> items(kBatch);
      for (size_t b = 0; b < kBatch; ++b) {
        items[b].intrinsics = k;
        items[b].mesh = -1;
        const int im_id = first + int(b);
        if (im_id >= c.frames) continue;
        const auto [R, t] = pose_at(im_id / c.fps);
        items[b].mesh = int(s);
        items[b].pose = render_pose(R, t);
        scene.gt[im_id] = {{o.obj_id, R, t * 1e-3}};
        bop::CameraInfo cam;
        cam.K = matrix_K(k);
        cam.depth_scale = c.depth_scale;
        scene.camera[im_id] = cam;
      }
      const std::vector<RenderedImage> images = renderer.render(items, c.width, c.height);
      for (size_t b = 0; b < kBatch && first + int(b) < c.frames; ++b) {
        const int im_id = first + int(b);
        const RenderedImage& im = images[b];
        std::vector<bool> covered(hw);
        for (size_t i = 0; i < hw; ++i) covered[i] = im.mask[i] > 0.5f;
        bop::write_rgb(bop::rgb_path(dir, im_id), composite(im, covered, background, light));
        bop::write_depth(bop::depth_path(dir, im_id), depth_metres(im), c.depth_scale);
        const data::ImageU8 mask = mask_where(c.width, c.height, [&](size_t i) { return covered[i]; });
        bop::write_mask(bop::mask_path(dir, im_id, 0), mask);
        bop::write_mask(bop::mask_visib_path(dir, im_id, 0), mask);
        const bop::GtInstance& gt = scene.gt[im_id][0];
        scene.gt_info[im_id] = {gt_info_of(mask, mask, projected_box(o.mesh, gt.R_m2c, gt.t_m2c_m * 1e3, k))};
      }
      const int written = std::min(first + int(kBatch), c.frames);
      if (c.progress && (written % 40 == 0 || written == c.frames))
        c.progress(fmt::format("synth sequence: scene {} ({}) {}/{} frames", scene_index, o.name, written, c.frames));
    }
    bop::write_scene(dir, scene);
  }
}

}  // namespace vkp::synth
