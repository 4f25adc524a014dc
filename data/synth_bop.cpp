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
#include "runtime/atomic_file.h"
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
  write_file_atomically(path, j.dump(2) + "\n");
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

std::array<int, 4> mask_box(const data::ImageU8& mask) {
  int x0 = mask.width, y0 = mask.height, x1 = -1, y1 = -1;
  for (int y = 0; y < mask.height; ++y)
    for (int x = 0; x < mask.width; ++x)
      if (mask.at(x, y)) x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
  if (x1 < 0) return {-1, -1, -1, -1};
  return {x0, y0, x1 - x0, y1 - y0};  // misc.calc_2d_bbox: max - min, not the pixel count
}

namespace {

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

bool reaches_border(const data::ImageU8& m) {
  for (int x = 0; x < m.width; ++x)
    if (m.at(x, 0) || m.at(x, m.height - 1)) return true;
  for (int y = 0; y < m.height; ++y)
    if (m.at(0, y) || m.at(m.width - 1, y)) return true;
  return false;
}

// An image mask placed in the middle of the enlarged canvas (synth_gt_info.h), nothing around it.
data::ImageU8 embedded_in_canvas(const data::ImageU8& m) {
  data::ImageU8 canvas(3 * m.width, 3 * m.height, 1);
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x) canvas.at(x + m.width, y + m.height) = m.at(x, y);
  return canvas;
}

}  // namespace

CameraIntrinsics silhouette_canvas(const CameraIntrinsics& k, int width, int height) {
  return {k.fx, k.fy, k.cx + width, k.cy + height};
}

data::ImageU8 image_part(const data::ImageU8& canvas, int width, int height) {
  if (canvas.width != 3 * width || canvas.height != 3 * height)
    fail("gt info: a {}x{} canvas for a {}x{} image (expected 3x each)", canvas.width, canvas.height, width, height);
  data::ImageU8 m(width, height, 1);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) m.at(x, y) = canvas.at(x + width, y + height);
  return m;
}

bop::GtInfo gt_info_of_canvas(const data::ImageU8& canvas, const data::ImageU8& mask_visib,
                              const std::vector<bool>& depth_valid) {
  const int width = mask_visib.width, height = mask_visib.height;
  const data::ImageU8 in_image = image_part(canvas, width, height);
  bop::GtInfo info;
  info.px_count_all = 0, info.px_count_valid = 0, info.px_count_visib = 0;
  for (uint8_t p : canvas.pixels) info.px_count_all += p != 0;
  for (size_t i = 0; i < in_image.pixels.size(); ++i) {
    info.px_count_valid += in_image.pixels[i] != 0 && depth_valid[i];
    info.px_count_visib += mask_visib.pixels[i] != 0;
  }
  info.visib_fract = info.px_count_all ? double(info.px_count_visib) / info.px_count_all : 0.0;
  if (info.px_count_visib == 0) return info;  // both boxes stay [-1, -1, -1, -1]
  info.bbox_obj = mask_box(canvas);
  info.bbox_obj[0] -= width, info.bbox_obj[1] -= height;  // back to image coordinates
  info.bbox_visib = mask_box(mask_visib);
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
  if (c.instances_per_object < 1)
    fail("synth bop: --instances-per-object {} must be at least 1", c.instances_per_object);
  const std::vector<SynthObject> objects = make_objects(c.seed, c.surface_pattern, c.obj_ids);
  write_models(out_dir, objects);
  const CameraIntrinsics k = scaled_intrinsics(c.fx, c.fy, c.cx, c.cy, c.width, c.height);
  write_camera_json(out_dir, c.width, c.height, k, c.depth_scale);
  const int objects_per_image = std::min<int>(c.objects_per_image, int(objects.size()));
  const int per_image = objects_per_image * c.instances_per_object;  // instances
  const CameraIntrinsics canvas_k = silhouette_canvas(k, c.width, c.height);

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
        // Which objects (distinct, each instances_per_object times in a row), where, and who occludes whom.
        std::vector<int> order(objects.size());
        for (size_t i = 0; i < order.size(); ++i) order[i] = int(i);
        for (size_t i = order.size() - 1; i > 0; --i) std::swap(order[i], order[size_t(rng.below(i + 1))]);
        std::vector<RenderItem> items;
        std::vector<bop::GtInstance> instances;
        std::vector<Eigen::Vector2d> centres_px;
        std::vector<double> depths;
        for (int slot = 0; slot < per_image; ++slot) {
          const int mesh = order[size_t(slot / c.instances_per_object)];
          const SynthObject& o = objects[size_t(mesh)];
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
          item.mesh = mesh;
          item.pose = render_pose(R, t);
          item.intrinsics = k;
          items.push_back(item);
          instances.push_back({o.obj_id, R, t * 1e-3});
        }
        const data::ImageU8 background = background_image(c.width, c.height, rng);
        const Lighting light = random_lighting(rng);
        const RenderedImage scene_image = scene_renderer.render(items, c.width, c.height)[0];
        // Each object alone, for its full silhouette (synth_gt_info.h): rendered in the image, and again on the
        // enlarged canvas only when it reaches the image border (9 times the pixels, which only those pay for).
        const std::vector<RenderedImage> alone = alone_renderer.render(items, c.width, c.height);

        const size_t hw = size_t(c.width) * size_t(c.height);
        std::vector<bool> covered(hw), depth_valid(hw);
        for (size_t i = 0; i < hw; ++i) covered[i] = scene_image.instances[i] > 0;
        for (size_t i = 0; i < hw; ++i) depth_valid[i] = scene_image.depth[i] > 0;
        bop::write_rgb(bop::rgb_path(dir, im_id), composite(scene_image, covered, background, light));
        bop::write_depth(bop::depth_path(dir, im_id), depth_metres(scene_image), c.depth_scale);
        std::vector<bop::GtInfo> infos;
        for (int slot = 0; slot < per_image; ++slot) {
          data::ImageU8 mask_all =
              mask_where(c.width, c.height, [&](size_t i) { return alone[size_t(slot)].mask[i] > 0.5f; });
          data::ImageU8 silhouette = embedded_in_canvas(mask_all);
          if (reaches_border(mask_all)) {
            RenderItem item = items[size_t(slot)];
            item.intrinsics = canvas_k;
            const RenderedImage large = alone_renderer.render({item}, 3 * c.width, 3 * c.height)[0];
            silhouette = mask_where(3 * c.width, 3 * c.height, [&](size_t i) { return large.mask[i] > 0.5f; });
            mask_all = image_part(silhouette, c.width, c.height);
          }
          // Visible: this instance's pixels of the scene render, within its silhouette (as the toolkit's visibility
          // mask lies within the rendered one, whatever rounding the two renders differ by).
          const data::ImageU8 mask_visib = mask_where(c.width, c.height, [&](size_t i) {
            return scene_image.instances[i] == slot + 1 && mask_all.pixels[i] != 0;
          });
          bop::write_mask(bop::mask_path(dir, im_id, slot), mask_all);
          bop::write_mask(bop::mask_visib_path(dir, im_id, slot), mask_visib);
          infos.push_back(gt_info_of_canvas(silhouette, mask_visib, depth_valid));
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
  const CameraIntrinsics canvas_k = silhouette_canvas(k, c.width, c.height);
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
        std::vector<bool> depth_valid(hw);
        for (size_t i = 0; i < hw; ++i) depth_valid[i] = im.depth[i] > 0;
        // The full silhouette for scene_gt_info (synth_gt_info.h): a mask clear of the image border is all of it
        // (one object, whose projection is connected); one that reaches the border is rendered again on the
        // enlarged canvas, which only those frames pay for.
        data::ImageU8 mask = mask_where(c.width, c.height, [&](size_t i) { return covered[i]; });
        data::ImageU8 silhouette = embedded_in_canvas(mask);
        if (reaches_border(mask)) {
          RenderItem item = items[b];
          item.intrinsics = canvas_k;
          const RenderedImage large = renderer.render({item}, 3 * c.width, 3 * c.height)[0];
          silhouette = mask_where(3 * c.width, 3 * c.height, [&](size_t i) { return large.mask[i] > 0.5f; });
          mask = image_part(silhouette, c.width, c.height);
        }
        bop::write_mask(bop::mask_path(dir, im_id, 0), mask);
        bop::write_mask(bop::mask_visib_path(dir, im_id, 0), mask);
        scene.gt_info[im_id] = {gt_info_of_canvas(silhouette, mask, depth_valid)};
      }
      const int written = std::min(first + int(kBatch), c.frames);
      if (c.progress && (written % 40 == 0 || written == c.frames))
        c.progress(fmt::format("synth sequence: scene {} ({}) {}/{} frames", scene_index, o.name, written, c.frames));
    }
    bop::write_scene(dir, scene);
  }
}

}  // namespace vkp::synth
