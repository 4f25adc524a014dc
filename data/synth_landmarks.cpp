// A synthetic Cambridge Landmarks scene (see synth.h): a paved square ringed by textured buildings, seen from
// camera paths that walk one route around it. World frame: z up, metres in the files, millimetres for the renderer.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>

#include "data/bop.h"
#include "data/cambridge.h"
#include "data/synth.h"
#include "data/synth_textures.h"
#include "render/renderer.h"
#include "runtime/error.h"

namespace vkp::synth {

namespace fs = std::filesystem;

namespace {

constexpr double kPi = 3.14159265358979323846;

// One textured quad per call: corners counter-clockwise seen from the side `normal` points to, uv repeats.
void add_quad(Mesh& m, const std::array<Eigen::Vector3d, 4>& corners, const Eigen::Vector3d& normal,
              const std::array<Eigen::Vector2d, 4>& uvs) {
  const uint32_t base = uint32_t(m.vertex_count());
  for (int i = 0; i < 4; ++i) {
    for (int k = 0; k < 3; ++k) m.positions.push_back(float(corners[size_t(i)][k]));
    for (int k = 0; k < 3; ++k) m.normals.push_back(float(normal[k]));
    m.uvs.insert(m.uvs.end(), {float(uvs[size_t(i)].x()), float(uvs[size_t(i)].y())});
  }
  m.indices.insert(m.indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
}

// The ground as a grid of `cells` x `cells` quads (small triangles keep the renderer's large-triangle pass short).
Mesh make_ground(double half_mm, int cells, double tile_mm, Texture texture) {
  Mesh m;
  m.name = "ground";
  const double step = 2 * half_mm / cells;
  for (int j = 0; j < cells; ++j)
    for (int i = 0; i < cells; ++i) {
      const double x0 = -half_mm + i * step, y0 = -half_mm + j * step, x1 = x0 + step, y1 = y0 + step;
      auto uv = [&](double x, double y) { return Eigen::Vector2d(x / tile_mm, y / tile_mm); };
      add_quad(m, {Eigen::Vector3d(x0, y0, 0), {x1, y0, 0}, {x1, y1, 0}, {x0, y1, 0}}, Eigen::Vector3d::UnitZ(),
               {uv(x0, y0), uv(x1, y0), uv(x1, y1), uv(x0, y1)});
    }
  m.texture = std::move(texture);
  m.validate();
  return m;
}

// A building: four walls split into `floors` x columns panels with the facade tile repeated every tile_mm, and a
// flat roof (which maps to the wall colour at the texture's corner).
Mesh make_building(const Eigen::Vector2d& centre, double size_x, double size_y, double height, double yaw,
                   double tile_mm, Texture texture) {
  Mesh m;
  m.name = "building";
  const Eigen::Matrix3d R = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d c(centre.x(), centre.y(), 0);
  auto world = [&](double x, double y, double z) { return Eigen::Vector3d(R * Eigen::Vector3d(x, y, z) + c); };
  const double hx = size_x / 2, hy = size_y / 2;
  // Walls in order around the footprint, each from corner a to corner b (counter-clockwise seen from above).
  const std::array<Eigen::Vector2d, 5> corner = {Eigen::Vector2d(-hx, -hy), {hx, -hy}, {hx, hy}, {-hx, hy}, {-hx, -hy}};
  for (int w = 0; w < 4; ++w) {
    const Eigen::Vector2d a = corner[size_t(w)], b = corner[size_t(w + 1)];
    const double length = (b - a).norm();
    const Eigen::Vector2d d = (b - a) / length;
    const Eigen::Vector3d normal = R * Eigen::Vector3d(d.y(), -d.x(), 0);
    const int columns = std::max(1, int(std::ceil(length / tile_mm))),
              floors = std::max(1, int(std::ceil(height / tile_mm)));
    for (int j = 0; j < floors; ++j)
      for (int i = 0; i < columns; ++i) {
        const double s0 = length * i / columns, s1 = length * (i + 1) / columns;
        const double z0 = height * j / floors, z1 = height * (j + 1) / floors;
        const Eigen::Vector2d p0 = a + d * s0, p1 = a + d * s1;
        add_quad(m,
                 {world(p0.x(), p0.y(), z0), world(p1.x(), p1.y(), z0), world(p1.x(), p1.y(), z1),
                  world(p0.x(), p0.y(), z1)},
                 normal,
                 {Eigen::Vector2d(s0 / tile_mm, z0 / tile_mm),
                  {s1 / tile_mm, z0 / tile_mm},
                  {s1 / tile_mm, z1 / tile_mm},
                  {s0 / tile_mm, z1 / tile_mm}});
      }
  }
  const Eigen::Vector2d roof_uv(0.01, 0.01);
  add_quad(m, {world(-hx, -hy, height), world(hx, -hy, height), world(hx, hy, height), world(-hx, hy, height)},
           Eigen::Vector3d::UnitZ(), {roof_uv, roof_uv, roof_uv, roof_uv});
  m.texture = std::move(texture);
  m.validate();
  return m;
}

// World -> camera rotation of a camera at `eye` looking along `forward` (OpenCV axes; world z is up).
Eigen::Matrix3d look_rotation(const Eigen::Vector3d& forward_in) {
  const Eigen::Vector3d forward = forward_in.normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d R_cw;  // rows: the camera axes in world coordinates
  R_cw.row(0) = right.transpose();
  R_cw.row(1) = down.transpose();
  R_cw.row(2) = forward.transpose();
  return R_cw;
}

}  // namespace

void generate_landmarks(const std::string& out_dir, const LandmarksSynthConfig& c, std::shared_ptr<Device> device) {
  if (c.frames_per_sequence < 1) fail("synth landmarks: --frames {} must be at least 1", c.frames_per_sequence);
  Rng rng(c.seed, "synth_landmarks");
  std::vector<Mesh> meshes;
  meshes.push_back(make_ground(120000, 24, 4000, ground_texture(256, rng)));
  // Buildings on a ring around the square, facing its centre, with gaps between them.
  for (int b = 0; b < c.buildings; ++b) {
    const double angle = 2 * kPi * (b + rng.uniform(-0.15, 0.15)) / c.buildings;
    const double radius = rng.uniform(38000, 60000);
    const Eigen::Vector2d centre(radius * std::cos(angle), radius * std::sin(angle));
    meshes.push_back(make_building(centre, rng.uniform(12000, 24000), rng.uniform(10000, 18000),
                                   rng.uniform(9000, 30000), angle + kPi / 2 + rng.uniform(-0.2, 0.2), 6000,
                                   facade_texture(128, rng)));
  }
  RenderSettings settings;
  settings.items_per_image = int(meshes.size());
  settings.near_mm = 200;
  settings.far_mm = 400000;
  settings.ambient = 0.55f;
  settings.diffuse = 0.45f;
  settings.specular = 0.05f;
  settings.background = {0.62f, 0.75f, 0.92f};  // sky
  Renderer renderer(device, settings);
  for (Mesh& m : meshes) renderer.add_mesh(std::move(m));
  const CameraIntrinsics k{c.fx, c.fy, (c.width - 1) / 2.0, (c.height - 1) / 2.0};

  // The scene's route: an arc around the square. As in Cambridge Landmarks, whose train and test sequences are
  // separate walks over one area, every sequence walks this route, so a held-out walk passes places the training
  // walks saw.
  Rng route(c.seed, "landmarks_route");
  const double route_radius = route.uniform(11000, 19000), route_start = route.uniform(0, 2 * kPi);
  const double route_sweep = route.uniform(1.2, 1.6);
  auto write_split = [&](const std::string& file, int first_sequence, int sequences) {
    std::vector<cambridge::Frame> frames;
    for (int s = first_sequence; s < first_sequence + sequences; ++s) {
      // A walk along the route at eye height, looking outwards at the buildings with a wobble. Training walks weave
      // across a band of +-3 m about the route, each in its own phase; held-out walks keep a distance inside it.
      Rng path(c.seed, "landmarks_path_" + std::to_string(s));
      const bool training = s < c.train_sequences;
      const double phase = 2 * kPi * (s + path.uniform(0, 0.3)) / std::max(1, c.train_sequences);
      const double held_out_offset = path.uniform(-2500, 2500);
      auto radius = [&](double u) {
        return route_radius + (training ? 3000 * std::sin(2 * kPi * 1.5 * u + phase) : held_out_offset);
      };
      const double start_offset = training ? path.uniform(-0.1, 0) : path.uniform(0.05, 0.1);
      const double start = route_start + start_offset;
      const double sweep = training ? route_sweep * path.uniform(1.0, 1.05)
                                    : (route_sweep - 0.15 - start_offset) * path.uniform(0.95, 1.0);
      const double look_offset = path.uniform(-0.4, 0.4), wobble = path.uniform(0.05, 0.15);
      for (int f = 0; f < c.frames_per_sequence; ++f) {
        const double u = c.frames_per_sequence > 1 ? double(f) / (c.frames_per_sequence - 1) : 0.0;
        const double a = start + sweep * u;
        const Eigen::Vector3d eye(radius(u) * std::cos(a), radius(u) * std::sin(a), 1700 + 150 * std::sin(9 * u));
        const double heading = a + look_offset + wobble * std::sin(7 * u + s);
        const Eigen::Vector3d forward(std::cos(heading), std::sin(heading), 0.08 + 0.05 * std::sin(5 * u));
        const Eigen::Matrix3d R_cw = look_rotation(forward);
        std::vector<RenderItem> items(meshes.size());
        for (size_t m = 0; m < items.size(); ++m) {
          items[m].mesh = int(m);
          items[m].intrinsics = k;
          items[m].pose = render_pose(R_cw, -R_cw * eye);
        }
        const RenderedImage im = renderer.render(items, c.width, c.height)[0];
        const size_t hw = size_t(c.width) * size_t(c.height);
        data::ImageU8 rgb(c.width, c.height, 3);
        for (size_t i = 0; i < hw; ++i)
          for (size_t ch = 0; ch < 3; ++ch)
            rgb.pixels[3 * i + ch] = uint8_t(std::clamp(im.rgb[ch * hw + i], 0.0f, 1.0f) * 255.0f + 0.5f);
        const std::string name = fmt::format("seq{}/frame{:05d}.png", s + 1, f + 1);
        bop::write_rgb((fs::path(out_dir) / name).string(), rgb);
        // Camera centre (m) and the world -> camera rotation as W P Q R.
        frames.push_back({name, eye * 1e-3, Eigen::Quaterniond(R_cw).normalized()});
      }
      if (c.progress)
        c.progress(fmt::format("synth landmarks: seq{} ({} frames) -> {}", s + 1, c.frames_per_sequence, file));
    }
    cambridge::write_frames((fs::path(out_dir) / file).string(), frames);
  };
  fs::create_directories(out_dir);
  write_split("dataset_train.txt", 0, c.train_sequences);
  write_split("dataset_test.txt", c.train_sequences, c.test_sequences);
}

}  // namespace vkp::synth
