// Procedural objects for the synthetic datasets (see synth_objects.h).
#include "data/synth_objects.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>

#include "runtime/error.h"
#include "runtime/random.h"

namespace vkp::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;
using Rgb = std::array<float, 3>;

// A point of a revolution profile: radius and height (mm), the outward normal in the (r, z) plane, its colour.
struct ProfilePoint {
  double r, z, nr, nz;
  Rgb color;
};

// The surface swept by rotating each profile segment about the z axis (`sectors` steps). Segments meet at hard
// edges (their vertices are not shared). Profiles run so that (dz, -dr) points outwards, which makes the
// triangles counter-clockwise seen from outside.
Mesh make_revolution(const std::vector<std::vector<ProfilePoint>>& segments, int sectors, const std::string& name) {
  Mesh mesh;
  mesh.name = name;
  for (const auto& segment : segments) {
    const uint32_t base = uint32_t(mesh.vertex_count());
    const uint32_t columns = uint32_t(sectors) + 1;
    for (const ProfilePoint& p : segment)
      for (int j = 0; j <= sectors; ++j) {
        const double phi = 2 * kPi * j / sectors, c = std::cos(phi), s = std::sin(phi);
        mesh.positions.insert(mesh.positions.end(), {float(p.r * c), float(p.r * s), float(p.z)});
        mesh.normals.insert(mesh.normals.end(), {float(p.nr * c), float(p.nr * s), float(p.nz)});
        mesh.colors.insert(mesh.colors.end(), p.color.begin(), p.color.end());
      }
    for (uint32_t i = 0; i + 1 < segment.size(); ++i)
      for (uint32_t j = 0; j < uint32_t(sectors); ++j) {
        const uint32_t a = base + i * columns + j, b = a + 1, d = a + columns, c = d + 1;
        if (segment[i].r > 0) mesh.indices.insert(mesh.indices.end(), {a, b, c});  // r = 0: a fan apex, no area
        if (segment[i + 1].r > 0) mesh.indices.insert(mesh.indices.end(), {a, c, d});
      }
  }
  mesh.validate();
  return mesh;
}

// A straight profile segment from (r0, z0) to (r1, z1) in `steps` pieces, colour by height.
std::vector<ProfilePoint> line(double r0, double z0, double r1, double z1, int steps,
                               const std::function<Rgb(double z)>& color) {
  const double dr = r1 - r0, dz = z1 - z0, len = std::hypot(dr, dz);
  std::vector<ProfilePoint> points;
  for (int i = 0; i <= steps; ++i) {
    const double f = double(i) / steps, z = z0 + f * dz;
    points.push_back({r0 + f * dr, z, dz / len, -dr / len, color(z)});
  }
  return points;
}

void transform(Mesh& mesh, const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    Eigen::Vector3d p(mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]);
    p = R * p + t;
    for (int k = 0; k < 3; ++k) mesh.positions[3 * v + size_t(k)] = float(p[k]);
    if (!mesh.normals.empty()) {
      Eigen::Vector3d n(mesh.normals[3 * v], mesh.normals[3 * v + 1], mesh.normals[3 * v + 2]);
      n = R * n;
      for (int k = 0; k < 3; ++k) mesh.normals[3 * v + size_t(k)] = float(n[k]);
    }
  }
}

void append(Mesh& into, const Mesh& part) {
  const uint32_t base = uint32_t(into.vertex_count());
  into.positions.insert(into.positions.end(), part.positions.begin(), part.positions.end());
  into.normals.insert(into.normals.end(), part.normals.begin(), part.normals.end());
  into.colors.insert(into.colors.end(), part.colors.begin(), part.colors.end());
  for (uint32_t i : part.indices) into.indices.push_back(base + i);
}

void paint(Mesh& mesh, Rgb color) {
  mesh.colors.clear();
  for (size_t v = 0; v < mesh.vertex_count(); ++v) mesh.colors.insert(mesh.colors.end(), color.begin(), color.end());
}

// Moves the bounding-box centre to the origin (BOP's model frame).
void center(Mesh& mesh) {
  double c[3];
  mesh.bounding_center(c);
  transform(mesh, Eigen::Matrix3d::Identity(), -Eigen::Vector3d(c[0], c[1], c[2]));
}

// Splits every triangle into four, `levels` times. An edge's midpoint is made once and shared by the triangles on
// both sides, and coinciding vertices of different faces get bit-identical midpoints, so no cracks open. Normals
// are interpolated and renormalised, colours interpolated.
void subdivide(Mesh& mesh, int levels) {
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> midpoints;
    auto midpoint = [&](uint32_t a, uint32_t b) {
      const auto key = std::minmax(a, b);
      if (auto it = midpoints.find(key); it != midpoints.end()) return it->second;
      const uint32_t m = uint32_t(mesh.vertex_count());
      auto mean = [&](std::vector<float>& v) {
        for (size_t k = 0; k < 3; ++k) v.push_back(0.5f * (v[3 * key.first + k] + v[3 * key.second + k]));
      };
      mean(mesh.positions);
      if (!mesh.colors.empty()) mean(mesh.colors);
      if (!mesh.normals.empty()) {
        mean(mesh.normals);
        Eigen::Map<Eigen::Vector3f>(&mesh.normals[3 * m]).normalize();
      }
      midpoints.emplace(key, m);
      return m;
    };
    std::vector<uint32_t> indices;
    indices.reserve(4 * mesh.indices.size());
    for (size_t t = 0; t < mesh.triangle_count(); ++t) {
      const uint32_t a = mesh.indices[3 * t], b = mesh.indices[3 * t + 1], c = mesh.indices[3 * t + 2];
      const uint32_t ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      indices.insert(indices.end(), {a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca});
    }
    mesh.indices = std::move(indices);
  }
}

// A smooth, non-repeating surface pattern on model space: a sum of plane waves with random directions, wavelengths
// of 16-40 mm and phases, squashed to a brightness factor in [0.45, 1]. The objects' colours are multiplied by it,
// as the prints and scuffs of real objects do, so that the surface inside a silhouette shows where it moves when
// the object turns (on a one-colour face only the edges do).
class SurfacePattern {
 public:
  explicit SurfacePattern(Rng rng) {
    for (Wave& w : waves_) {
      Eigen::Vector3d d(rng.normal(), rng.normal(), rng.normal());
      w.k = d.normalized() * (2 * kPi / rng.uniform(16, 40));
      w.phase = rng.uniform(0, 2 * kPi);
    }
  }
  float brightness(const Eigen::Vector3d& p_mm) const {
    double sum = 0;
    for (const Wave& w : waves_) sum += std::sin(w.k.dot(p_mm) + w.phase);
    return float(0.725 + 0.275 * std::tanh(1.5 * sum / std::sqrt(0.5 * double(waves_.size()))));
  }
  // Multiplies each vertex colour by the pattern at fold(vertex position): the identity for an asymmetric object,
  // a map onto a fundamental domain of the symmetries for a symmetric one (the pattern must keep them).
  void paint(Mesh& mesh, const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& fold) const {
    for (size_t v = 0; v < mesh.vertex_count(); ++v) {
      const float f = brightness(fold(Eigen::Vector3d(mesh.positions[3 * v], mesh.positions[3 * v + 1],
                                                      mesh.positions[3 * v + 2])));
      for (size_t k = 0; k < 3; ++k) mesh.colors[3 * v + k] *= f;
    }
  }
  // The same on a revolution profile point (r, z), so every sector gets the same colour and the symmetry holds.
  Rgb on_profile(double r, double z, Rgb color) const {
    const float f = brightness(Eigen::Vector3d(r, 0, z));
    return {color[0] * f, color[1] * f, color[2] * f};
  }

 private:
  struct Wave {
    Eigen::Vector3d k;
    double phase;
  };
  std::array<Wave, 8> waves_;
};

Rgb random_color(Rng& rng) {
  // Saturated colours that stay readable under the renderer's Phong shading.
  const double h = rng.uniform() * 6, s = rng.uniform(0.5, 0.9), v = rng.uniform(0.6, 0.95);
  const int i = int(h) % 6;
  const double f = h - std::floor(h), p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  const double rgb[6][3] = {{v, t, p}, {q, v, p}, {p, v, t}, {p, q, v}, {t, p, v}, {v, p, q}};
  return {float(rgb[i][0]), float(rgb[i][1]), float(rgb[i][2])};
}

Eigen::Matrix4d rotation_180(int axis) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (int k = 0; k < 3; ++k)
    if (k != axis) T(k, k) = -1;
  return T;
}

// A box whose faces are n x n grids of quads with alternating colours, each face a different pair: asymmetric in
// colour although its shape is a box.
Mesh make_checker_block(double sx, double sy, double sz, int n, Rng& rng) {
  Mesh mesh;
  mesh.name = "checker_block";
  const double h[3] = {sx / 2, sy / 2, sz / 2};
  for (int axis = 0; axis < 3; ++axis)
    for (int sign = -1; sign <= 1; sign += 2) {
      const Rgb a = random_color(rng), b = random_color(rng);
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          const uint32_t base = uint32_t(mesh.vertex_count());
          const double corners[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
          // A brightness ramp across the face on top of the checker, so no face maps onto itself either.
          const float ramp = 0.6f + 0.4f * float(i + j) / float(2 * n - 2);
          const Rgb& c = (i + j) % 2 ? a : b;
          for (const auto& k : corners) {
            double p[3];
            p[axis] = sign * h[axis];
            p[u] = -h[u] + 2 * h[u] * (i + k[0]) / n;
            p[v] = -h[v] + 2 * h[v] * (j + k[1]) / n;
            mesh.positions.insert(mesh.positions.end(), {float(p[0]), float(p[1]), float(p[2])});
            float normal[3] = {0, 0, 0};
            normal[axis] = float(sign);
            mesh.normals.insert(mesh.normals.end(), normal, normal + 3);
            mesh.colors.insert(mesh.colors.end(), {c[0] * ramp, c[1] * ramp, c[2] * ramp});
          }
          if (sign > 0)
            mesh.indices.insert(mesh.indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
          else
            mesh.indices.insert(mesh.indices.end(), {base, base + 2, base + 1, base, base + 3, base + 2});
        }
    }
  mesh.validate();
  return mesh;
}

}  // namespace

const std::vector<std::string>& object_names() {
  static const std::vector<std::string> names = {"bumpy_sphere", "box",   "cylinder",     "torus",
                                                 "cone",         "drill", "checker_block"};
  return names;
}

bop::ModelInfo model_info(const Mesh& mesh, std::vector<Eigen::Matrix4d> symmetries_discrete_mm,
                          std::vector<bop::ContinuousSymmetry> symmetries_continuous) {
  if (mesh.vertex_count() == 0) fail("model_info: mesh '{}' has no vertices", mesh.name);
  std::vector<std::array<float, 3>> points(mesh.vertex_count());
  for (size_t v = 0; v < points.size(); ++v)
    points[v] = {mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]};
  std::sort(points.begin(), points.end());
  points.erase(std::unique(points.begin(), points.end()), points.end());
  bop::ModelInfo info;
  double max_sq = 0;
  for (size_t i = 0; i < points.size(); ++i)
    for (size_t j = i + 1; j < points.size(); ++j) {
      double sq = 0;
      for (int k = 0; k < 3; ++k) {
        const double d = double(points[i][size_t(k)]) - double(points[j][size_t(k)]);
        sq += d * d;
      }
      max_sq = std::max(max_sq, sq);
    }
  info.diameter_m = std::sqrt(max_sq) * 1e-3;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (const auto& p : points)
    for (int k = 0; k < 3; ++k)
      lo[k] = std::min(lo[k], double(p[size_t(k)])), hi[k] = std::max(hi[k], double(p[size_t(k)]));
  info.min_m = lo * 1e-3;
  info.size_m = (hi - lo) * 1e-3;
  for (Eigen::Matrix4d& T : symmetries_discrete_mm) {
    T.block<3, 1>(0, 3) *= 1e-3;
    info.symmetries_discrete.push_back(T);
  }
  for (bop::ContinuousSymmetry s : symmetries_continuous) info.symmetries_continuous.push_back(s);
  return info;
}

SynthObject make_object(int obj_id, uint64_t seed, bool surface_pattern) {
  const auto& names = object_names();
  if (obj_id < 1 || obj_id > int(names.size()))
    fail("synth objects: obj_id {} is not one of 1..{}", obj_id, names.size());
  Rng rng(seed, "synth_object_" + std::to_string(obj_id));
  const double scale = rng.uniform(0.9, 1.1);
  const Rgb main = random_color(rng), second = random_color(rng), third = random_color(rng);
  // Its own stream, so the pattern leaves the other random choices as they were without it.
  const SurfacePattern pattern(Rng(seed, "synth_pattern_" + std::to_string(obj_id)));
  // Box-shaped parts are subdivided so the pattern has vertices to live on (2^levels pieces per edge).
  const int levels = surface_pattern ? 4 : 0;
  auto on_profile = [&](std::vector<std::vector<ProfilePoint>> segments, bool fold_z) {
    if (surface_pattern)
      for (auto& segment : segments)
        for (ProfilePoint& p : segment) p.color = pattern.on_profile(p.r, fold_z ? std::abs(p.z) : p.z, p.color);
    return segments;
  };
  SynthObject o;
  o.obj_id = obj_id;
  o.name = names[size_t(obj_id - 1)];
  std::vector<Eigen::Matrix4d> discrete;
  std::vector<bop::ContinuousSymmetry> continuous;
  const int sectors = 72;  // 5 degree steps: rotations by multiples of 5 degrees map the vertices onto each other
  switch (obj_id) {
    case 1: {  // bumpy sphere, ~100 mm, asymmetric bumps (the renderer's test object)
      o.mesh = make_bumpy_sphere(4, 45 * scale, 0.12, rng.next());
      break;
    }
    case 2: {  // plain box: the three 180-degree turns about its axes
      o.mesh = make_box(110 * scale, 70 * scale, 50 * scale);
      subdivide(o.mesh, levels);
      paint(o.mesh, main);
      // The three half turns flip the signs of two coordinates, so a pattern of |x|, |y|, |z| keeps them.
      if (surface_pattern) pattern.paint(o.mesh, [](const Eigen::Vector3d& p) { return p.cwiseAbs().eval(); });
      for (int axis = 0; axis < 3; ++axis) discrete.push_back(rotation_180(axis));
      break;
    }
    case 3: {  // cylinder (a can): continuous symmetry about z; the top cap's colour breaks the flip
      const double r = 35 * scale, h = 50 * scale;
      auto side = [&](double z) { return (int(std::floor((z + h) / (2 * h) * 5)) % 2) ? main : second; };
      o.mesh = make_revolution({line(0, -h, r, -h, 4, [&](double) { return second; }), line(r, -h, r, h, 20, side),
                                line(r, h, 0, h, 4, [&](double) { return third; })},
                               sectors, "cylinder");
      continuous.push_back({Eigen::Vector3d::UnitZ(), Eigen::Vector3d::Zero()});
      break;
    }
    case 4: {  // torus (a ring): continuous about z and the flip about x
      const double R = 50 * scale, r = 16 * scale;
      std::vector<ProfilePoint> circle;
      const int steps = 36;
      for (int i = 0; i <= steps; ++i) {
        const double th = 2 * kPi * i / steps;
        circle.push_back({R + r * std::cos(th), r * std::sin(th), std::cos(th), std::sin(th), main});
      }
      o.mesh = make_revolution(on_profile({circle}, true), sectors, "torus");  // |z|: the flip about x holds
      continuous.push_back({Eigen::Vector3d::UnitZ(), Eigen::Vector3d::Zero()});
      discrete.push_back(rotation_180(0));
      break;
    }
    case 5: {  // cone: continuous about z
      const double r = 40 * scale, h = 55 * scale;
      auto band = [&](double z) { return z < 0 ? main : second; };
      o.mesh = make_revolution(
          on_profile({line(0, -h, r, -h, 4, [&](double) { return third; }), line(r, -h, 0, h, 24, band)}, false),
          sectors, "cone");
      continuous.push_back({Eigen::Vector3d::UnitZ(), Eigen::Vector3d::Zero()});
      break;
    }
    case 6: {  // drill-like composite: grip, barrel along x, chuck, battery: asymmetric
      Mesh drill;
      drill.name = "drill";
      Mesh grip = make_box(32 * scale, 90 * scale, 40 * scale);
      subdivide(grip, levels);
      paint(grip, main);
      transform(grip, Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 0));
      append(drill, grip);
      Mesh battery = make_box(60 * scale, 22 * scale, 50 * scale);
      subdivide(battery, levels);
      paint(battery, third);
      transform(battery, Eigen::Matrix3d::Identity(), Eigen::Vector3d(5 * scale, 56 * scale, 0));
      append(drill, battery);
      const double br = 22 * scale, bh = 50 * scale;
      auto c2 = [&](double) { return second; };
      Mesh barrel = make_revolution(
          {line(0, -bh, br, -bh, 2, c2), line(br, -bh, br, bh, surface_pattern ? 16 : 8, c2), line(br, bh, 0, bh, 2, c2)}, 36, "barrel");
      // The revolution axis z becomes x; the barrel sits on top of the grip and sticks out forwards.
      const Eigen::Matrix3d z_to_x = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
      transform(barrel, z_to_x, Eigen::Vector3d(25 * scale, -45 * scale - br, 0));
      append(drill, barrel);
      auto c3 = [&](double) { return Rgb{0.3f, 0.3f, 0.32f}; };
      Mesh chuck = make_revolution({line(0, -15 * scale, 14 * scale, -15 * scale, 2, c3),
                                    line(14 * scale, -15 * scale, 6 * scale, 15 * scale, 4, c3),
                                    line(6 * scale, 15 * scale, 0, 15 * scale, 2, c3)},
                                   24, "chuck");
      transform(chuck, z_to_x, Eigen::Vector3d(25 * scale + bh + 15 * scale, -45 * scale - br, 0));
      append(drill, chuck);
      o.mesh = std::move(drill);
      break;
    }
    case 7: {  // checker-coloured block
      o.mesh = make_checker_block(90 * scale, 60 * scale, 45 * scale, 6, rng);
      subdivide(o.mesh, levels / 2);
      break;
    }
  }
  o.mesh.name = o.name;
  center(o.mesh);
  // The asymmetric objects take the pattern on the whole surface, after centring (model frame).
  if (surface_pattern && discrete.empty() && continuous.empty()) pattern.paint(o.mesh, [](const Eigen::Vector3d& p) { return p; });
  o.mesh.validate();
  o.info = model_info(o.mesh, discrete, continuous);
  return o;
}

std::vector<SynthObject> make_objects(uint64_t seed, bool surface_pattern, const std::vector<int>& obj_ids) {
  std::vector<SynthObject> objects;
  if (!obj_ids.empty()) {
    for (int id : obj_ids) objects.push_back(make_object(id, seed, surface_pattern));
    return objects;
  }
  for (int id = 1; id <= int(object_names().size()); ++id) objects.push_back(make_object(id, seed, surface_pattern));
  return objects;
}

void write_models(const std::string& dataset_root, const std::vector<SynthObject>& objects) {
  std::filesystem::create_directories(std::filesystem::path(dataset_root) / "models");
  bop::ModelsInfo info;
  for (const SynthObject& o : objects) {
    save_ply(o.mesh, bop::model_path(dataset_root, o.obj_id), true);
    info[o.obj_id] = o.info;
  }
  bop::write_models_info(bop::models_info_path(dataset_root), info);
}

}  // namespace vkp::synth
