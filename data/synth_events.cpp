// ESIM-style event simulation and the synthetic Event Camera Dataset sequence (see synth.h).
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>

#include "data/bop.h"
#include "data/event_camera.h"
#include "data/synth.h"
#include "data/synth_objects.h"
#include "data/synth_textures.h"
#include "render/renderer.h"
#include "runtime/error.h"

namespace vkp::synth {

namespace fs = std::filesystem;
using event_camera::Event;

EventSimulator::EventSimulator(int width, int height, EventSimConfig config)
    : width_(width), height_(height), config_(config), rng_(config.seed, "event_simulator") {
  if (width <= 0 || height <= 0 || width > 65535 || height > 65535)
    fail("EventSimulator: sensor size {}x{}", width, height);
  const size_t n = size_t(width) * size_t(height);
  c_pos_.resize(n);
  c_neg_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    c_pos_[i] = std::max(config.min_contrast, config.contrast_pos + config.contrast_sigma * rng_.normal());
    c_neg_[i] = std::max(config.min_contrast, config.contrast_neg + config.contrast_sigma * rng_.normal());
  }
}

double EventSimulator::contrast(int x, int y, bool positive) const {
  const size_t i = size_t(y) * size_t(width_) + size_t(x);
  return positive ? c_pos_[i] : c_neg_[i];
}

std::vector<Event> EventSimulator::add_frame(double t_s, const std::vector<float>& intensity) {
  const size_t n = size_t(width_) * size_t(height_);
  if (intensity.size() != n)
    fail("EventSimulator::add_frame: {} intensities for a {}x{} sensor", intensity.size(), width_, height_);
  std::vector<double> level(n);
  for (size_t i = 0; i < n; ++i) level[i] = std::log(config_.log_eps + std::max(0.0, double(intensity[i])));
  std::vector<Event> events;
  if (!started_) {
    reference_ = level;
    previous_ = std::move(level);
    t_previous_ = t_s;
    started_ = true;
    return events;
  }
  if (!(t_s > t_previous_)) fail("EventSimulator::add_frame: time {} s does not follow {} s", t_s, t_previous_);
  const double t0 = t_previous_, dt = t_s - t0;
  for (size_t i = 0; i < n; ++i) {
    const double l0 = previous_[i], l1 = level[i];
    if (l1 == l0) continue;
    const uint16_t x = uint16_t(i % size_t(width_)), y = uint16_t(i / size_t(width_));
    double& ref = reference_[i];
    // Each crossing of ref +- C between l0 and l1 is an event at the linearly interpolated time.
    if (l1 > l0) {
      while (ref + c_pos_[i] <= l1) {
        ref += c_pos_[i];
        events.push_back({t0 + dt * std::clamp((ref - l0) / (l1 - l0), 0.0, 1.0), x, y, 1});
      }
    } else {
      while (ref - c_neg_[i] >= l1) {
        ref -= c_neg_[i];
        events.push_back({t0 + dt * std::clamp((ref - l0) / (l1 - l0), 0.0, 1.0), x, y, 0});
      }
    }
  }
  if (config_.noise_rate_hz > 0) {
    const double lambda = config_.noise_rate_hz * dt * double(n);
    size_t count = 0;
    if (lambda < 30) {  // Knuth's Poisson sampler
      const double limit = std::exp(-lambda);
      for (double p = rng_.uniform(); p > limit; p *= rng_.uniform()) ++count;
    } else {
      count = size_t(std::max(0.0, std::round(lambda + std::sqrt(lambda) * rng_.normal())));
    }
    for (size_t k = 0; k < count; ++k) {
      const size_t i = size_t(rng_.below(n));
      events.push_back({t0 + dt * (1.0 - rng_.uniform()), uint16_t(i % size_t(width_)), uint16_t(i / size_t(width_)),
                        uint8_t(rng_.below(2))});
    }
  }
  std::stable_sort(events.begin(), events.end(), [](const Event& a, const Event& b) { return a.t_s < b.t_s; });
  previous_ = std::move(level);
  t_previous_ = t_s;
  return events;
}

namespace {

// A textured plane facing the camera (-z normal) at depth z_mm, `cells` x `cells` quads.
Mesh make_poster(double width_mm, double height_mm, int cells, Texture texture) {
  Mesh m;
  m.name = "poster";
  for (int j = 0; j <= cells; ++j)
    for (int i = 0; i <= cells; ++i) {
      const double u = double(i) / cells, v = double(j) / cells;
      m.positions.insert(m.positions.end(), {float((u - 0.5) * width_mm), float((v - 0.5) * height_mm), 0.0f});
      m.normals.insert(m.normals.end(), {0.0f, 0.0f, -1.0f});
      m.uvs.insert(m.uvs.end(), {float(u), float(1 - v)});  // v = 0 at the texture's bottom; image y grows down
    }
  const uint32_t row = uint32_t(cells) + 1;
  for (uint32_t j = 0; j < uint32_t(cells); ++j)
    for (uint32_t i = 0; i < uint32_t(cells); ++i) {
      const uint32_t a = j * row + i, b = a + 1, c = a + row + 1, d = a + row;
      m.indices.insert(m.indices.end(), {a, c, b, a, d, c});  // counter-clockwise seen from -z
    }
  m.texture = std::move(texture);
  m.validate();
  return m;
}

// Camera pose in the world (the first camera frame, OpenCV axes) at time t: sinusoids in position and rotation.
struct CameraPath {
  Eigen::Vector3d pos_amp_mm, pos_freq, pos_phase, rot_amp, rot_freq, rot_phase;
  explicit CameraPath(Rng& rng) {
    for (int a = 0; a < 3; ++a) {
      pos_amp_mm[a] = rng.uniform(50, 110), pos_freq[a] = rng.uniform(0.3, 0.8), pos_phase[a] = rng.uniform(0, 6.283);
      rot_amp[a] = rng.uniform(0.05, 0.12), rot_freq[a] = rng.uniform(0.3, 0.7), rot_phase[a] = rng.uniform(0, 6.283);
    }
  }
  // Both start at zero (t = 0 is the world frame): sin(w t + phi) - sin(phi).
  Eigen::Vector3d position_mm(double t) const {
    Eigen::Vector3d p;
    for (int a = 0; a < 3; ++a)
      p[a] = pos_amp_mm[a] * (std::sin(6.283185307 * pos_freq[a] * t + pos_phase[a]) - std::sin(pos_phase[a]));
    return p;
  }
  Eigen::Matrix3d R_wc(double t) const {
    Eigen::Vector3d w;
    for (int a = 0; a < 3; ++a)
      w[a] = rot_amp[a] * (std::sin(6.283185307 * rot_freq[a] * t + rot_phase[a]) - std::sin(rot_phase[a]));
    return rotation_from_axis_angle(w);
  }
};

}  // namespace

void generate_events(const std::string& out_dir, const EventsSynthConfig& c, std::shared_ptr<Device> device) {
  if (!(c.duration_s > 0) || !(c.render_rate_hz > 0)) fail("synth events: --duration and --rate must be positive");
  Rng rng(c.seed, "synth_events");
  struct WorldMesh {
    Mesh mesh;
    Eigen::Matrix3d R_mw;
    Eigen::Vector3d t_mw_mm;
  };
  std::vector<WorldMesh> scene;
  scene.push_back({make_poster(3200, 2400, 8, poster_texture(1024, 768, rng)), Eigen::Matrix3d::Identity(),
                   Eigen::Vector3d(0, 0, 1000)});
  if (c.objects) {
    Eigen::Quaterniond q1(rng.normal(), rng.normal(), rng.normal(), rng.normal());
    Eigen::Quaterniond q2(rng.normal(), rng.normal(), rng.normal(), rng.normal());
    scene.push_back({make_object(1, c.seed).mesh, q1.normalized().toRotationMatrix(), Eigen::Vector3d(-140, 40, 600)});
    scene.push_back({make_object(6, c.seed).mesh, q2.normalized().toRotationMatrix(), Eigen::Vector3d(160, -30, 700)});
  }
  RenderSettings settings;
  settings.items_per_image = int(scene.size());
  settings.ambient = 0.6f;
  settings.diffuse = 0.4f;
  settings.specular = 0.0f;
  Renderer renderer(device, settings);
  for (const WorldMesh& m : scene) renderer.add_mesh(m.mesh);
  const CameraPath path(rng);
  const CameraIntrinsics k{c.fx, c.fy, c.cx, c.cy};

  fs::create_directories(fs::path(out_dir) / "images");
  auto file = [&](const char* name) { return (fs::path(out_dir) / name).string(); };
  EventSimConfig sim = c.sim;
  sim.seed = c.seed;
  EventSimulator simulator(c.width, c.height, sim);
  event_camera::EventWriter events(file("events.txt"));
  std::vector<event_camera::StampedImage> images;
  const int64_t frames = int64_t(std::llround(c.duration_s * c.render_rate_hz)) + 1;
  const int64_t image_stride = std::max<int64_t>(1, std::llround(c.render_rate_hz / c.image_rate_hz));
  constexpr int64_t kBatch = 16;
  const size_t hw = size_t(c.width) * size_t(c.height);
  size_t event_count = 0;
  for (int64_t first = 0; first < frames; first += kBatch) {
    std::vector<RenderItem> items;
    for (int64_t f = first; f < first + kBatch; ++f) {
      const double t = double(std::min(f, frames - 1)) / c.render_rate_hz;
      const Eigen::Matrix3d R_cw = path.R_wc(t).transpose();
      const Eigen::Vector3d p = path.position_mm(t);
      for (size_t m = 0; m < scene.size(); ++m) {
        RenderItem item;
        item.mesh = int(m);
        item.intrinsics = k;
        item.pose = render_pose(R_cw * scene[m].R_mw, R_cw * (scene[m].t_mw_mm - p));
        items.push_back(item);
      }
    }
    const std::vector<RenderedImage> rendered = renderer.render(items, c.width, c.height);
    for (int64_t f = first; f < std::min(first + kBatch, frames); ++f) {
      const RenderedImage& im = rendered[size_t(f - first)];
      std::vector<float> intensity(hw);
      for (size_t i = 0; i < hw; ++i)
        intensity[i] = 0.299f * im.rgb[i] + 0.587f * im.rgb[hw + i] + 0.114f * im.rgb[2 * hw + i];
      const double t = double(f) / c.render_rate_hz;
      for (const Event& e : simulator.add_frame(t, intensity)) events.write(e), ++event_count;
      if (f % image_stride == 0) {
        data::ImageU8 grey(c.width, c.height, 1);
        for (size_t i = 0; i < hw; ++i) grey.pixels[i] = uint8_t(std::clamp(intensity[i], 0.0f, 1.0f) * 255.0f + 0.5f);
        const std::string name = fmt::format("images/frame_{:08d}.png", images.size());
        bop::write_mask((fs::path(out_dir) / name).string(), grey);  // an 8-bit one-channel PNG, as DAVIS frames
        images.push_back({t, name});
      }
    }
    if (c.progress && ((first / kBatch) % 25 == 24 || first + kBatch >= frames))
      c.progress(fmt::format("synth events: {}/{} frames rendered, {} events", std::min(first + kBatch, frames), frames,
                             event_count));
  }
  events.close();
  event_camera::write_images(file("images.txt"), images);

  const double t_end = double(frames - 1) / c.render_rate_hz;
  std::vector<event_camera::StampedPose> poses;
  for (int64_t j = 0; double(j) / c.groundtruth_rate_hz <= t_end + 1e-12; ++j) {
    const double t = double(j) / c.groundtruth_rate_hz;
    poses.push_back({t, path.position_mm(t) * 1e-3, Eigen::Quaterniond(path.R_wc(t)).normalized()});
  }
  event_camera::write_groundtruth(file("groundtruth.txt"), poses);

  // IMU in the camera frame from central differences of the path: gyro = log(R(t-h)^T R(t+h)) / 2h, accelerometer
  // = R^T (a - g) with gravity along +y of the world (the first camera frame, y down).
  const double h = 1e-3;
  const Eigen::Vector3d gravity(0, 9.81, 0);
  std::vector<event_camera::ImuSample> imu;
  for (int64_t j = 0; double(j) / c.imu_rate_hz <= t_end + 1e-12; ++j) {
    const double t = double(j) / c.imu_rate_hz;
    const Eigen::AngleAxisd turn(path.R_wc(t - h).transpose() * path.R_wc(t + h));
    const Eigen::Vector3d gyro = turn.axis() * turn.angle() / (2 * h);
    const Eigen::Vector3d accel_world =
        (path.position_mm(t + h) - 2 * path.position_mm(t) + path.position_mm(t - h)) * 1e-3 / (h * h);
    imu.push_back({t, path.R_wc(t).transpose() * (accel_world - gravity), gyro});
  }
  event_camera::write_imu(file("imu.txt"), imu);
  event_camera::Calibration calib;
  calib.fx = c.fx, calib.fy = c.fy, calib.cx = c.cx, calib.cy = c.cy;
  event_camera::write_calib(file("calib.txt"), calib);
}

}  // namespace vkp::synth
