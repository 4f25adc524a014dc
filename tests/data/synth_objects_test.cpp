// The procedural object set: models_info entries against brute-force float64 computations on the written PLYs,
// declared symmetries mapping the mesh (shape and colour) onto itself, outward-facing triangles.
#include "data/synth_objects.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <map>

#include "data/bop.h"
#include "render/mesh.h"
#include "test_support.h"

namespace vkp {
namespace {

using Vec = Eigen::Vector3d;

std::vector<Vec> vertices(const Mesh& m) {
  std::vector<Vec> v;
  for (size_t i = 0; i < m.vertex_count(); ++i)
    v.emplace_back(m.positions[3 * i], m.positions[3 * i + 1], m.positions[3 * i + 2]);
  return v;
}

// Largest over the vertices of T(v) of the distance to the nearest vertex of the same colour (mm).
double symmetry_residual_mm(const Mesh& m, const Eigen::Matrix3d& R, const Vec& t_mm) {
  const std::vector<Vec> v = vertices(m);
  double worst = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    const Vec p = R * v[i] + t_mm;
    double best = INFINITY;
    for (size_t j = 0; j < v.size(); ++j) {
      bool same_colour = true;
      for (size_t c = 0; c < 3; ++c)
        same_colour = same_colour && std::abs(m.colors[3 * i + c] - m.colors[3 * j + c]) < 1e-6f;
      if (same_colour) best = std::min(best, (p - v[j]).norm());
    }
    worst = std::max(worst, best);
  }
  return worst;
}

class SynthObjectsTest : public test::TempDirTest {};

TEST_F(SynthObjectsTest, ModelsInfoMatchesBruteForceOnTheWrittenFiles) {
  const auto objects = synth::make_objects(3);
  ASSERT_GE(objects.size(), 6u);
  synth::write_models(dir_.string(), objects);
  const bop::ModelsInfo info = bop::read_models_info(bop::models_info_path(dir_.string()));
  ASSERT_EQ(info.size(), objects.size());
  size_t symmetric = 0;
  for (const auto& o : objects) {
    SCOPED_TRACE(o.name);
    const Mesh mesh = load_mesh(bop::model_path(dir_.string(), o.obj_id));
    EXPECT_FALSE(mesh.normals.empty());
    EXPECT_FALSE(mesh.colors.empty());
    const std::vector<Vec> v = vertices(mesh);
    double diameter = 0;
    Vec lo = Vec::Constant(INFINITY), hi = -lo;
    for (size_t i = 0; i < v.size(); ++i) {
      lo = lo.cwiseMin(v[i]), hi = hi.cwiseMax(v[i]);
      for (size_t j = 0; j < i; ++j) diameter = std::max(diameter, (v[i] - v[j]).norm());
    }
    const bop::ModelInfo& m = info.at(o.obj_id);
    EXPECT_NEAR(m.diameter_m * 1e3, diameter, 1e-6);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(m.min_m[a] * 1e3, lo[a], 1e-6);
      EXPECT_NEAR(m.size_m[a] * 1e3, hi[a] - lo[a], 1e-6);
      EXPECT_NEAR(lo[a] + hi[a], 0.0, 1e-3) << "model origin at the bounding-box centre";
    }
    EXPECT_GE(diameter, 60.0);
    EXPECT_LE(diameter, 200.0);
    symmetric += m.symmetric();
  }
  EXPECT_GE(symmetric, 2u);
}

TEST(SynthObjects, DeclaredSymmetriesMapTheMeshOntoItself) {
  for (const auto& o : synth::make_objects(5)) {
    SCOPED_TRACE(o.name);
    for (const Eigen::Matrix4d& T : o.info.symmetries_discrete)
      EXPECT_LT(symmetry_residual_mm(o.mesh, T.block<3, 3>(0, 0), T.block<3, 1>(0, 3) * 1e3), 1e-3);
    for (const bop::ContinuousSymmetry& s : o.info.symmetries_continuous)
      for (double deg : {10.0, 45.0, 90.0, 175.0}) {  // multiples of the meshes' 5-degree sectors
        const Eigen::Matrix3d R = Eigen::AngleAxisd(deg * M_PI / 180, s.axis.normalized()).toRotationMatrix();
        const Vec offset = s.offset_m * 1e3;
        EXPECT_LT(symmetry_residual_mm(o.mesh, R, offset - R * offset), 1e-3) << deg << " degrees";
      }
    if (!o.info.symmetric()) {
      // An asymmetric object is not mapped onto itself by a half turn about any axis.
      for (int axis = 0; axis < 3; ++axis) {
        const Eigen::Matrix3d R = Eigen::AngleAxisd(M_PI, Vec::Unit(axis)).toRotationMatrix();
        EXPECT_GT(symmetry_residual_mm(o.mesh, R, Vec::Zero()), 1.0) << "axis " << axis;
      }
    }
  }
}

TEST(SynthObjects, TrianglesFaceOutwards) {
  // Divergence theorem: sum over triangles of a . (b x c) / 6 is the enclosed volume, positive when every triangle is
  // counter-clockwise seen from outside. Each vertex normal agrees with its triangles' winding.
  for (const auto& o : synth::make_objects(1)) {
    SCOPED_TRACE(o.name);
    const std::vector<Vec> v = vertices(o.mesh);
    double volume = 0;
    size_t disagree = 0, faces = 0;
    for (size_t t = 0; t < o.mesh.triangle_count(); ++t) {
      const uint32_t* i = &o.mesh.indices[3 * t];
      const Vec a = v[i[0]], b = v[i[1]], c = v[i[2]];
      volume += a.dot(b.cross(c)) / 6;
      const Vec n = (b - a).cross(c - a);
      if (n.norm() < 1e-9) continue;
      ++faces;
      const Vec vn(o.mesh.normals[3 * i[0]], o.mesh.normals[3 * i[0] + 1], o.mesh.normals[3 * i[0] + 2]);
      disagree += n.dot(vn) <= 0;
    }
    EXPECT_GT(volume, 0.0);
    EXPECT_EQ(disagree, 0u) << "of " << faces;
  }
}

TEST(SynthObjects, DeterministicBySeed) {
  const auto a = synth::make_object(1, 7), b = synth::make_object(1, 7), c = synth::make_object(1, 8);
  EXPECT_EQ(a.mesh.positions, b.mesh.positions);
  EXPECT_EQ(a.mesh.colors, b.mesh.colors);
  EXPECT_NE(a.mesh.positions, c.mesh.positions);
  test::expect_error([] { synth::make_object(99, 0); }, {"obj_id 99"});
}


// Undirected edges keyed by their end points' positions: the count of triangles on each.
std::map<std::pair<std::array<float, 3>, std::array<float, 3>>, int> edge_uses(const Mesh& m) {
  std::map<std::pair<std::array<float, 3>, std::array<float, 3>>, int> uses;
  auto at = [&](uint32_t i) {
    return std::array<float, 3>{m.positions[3 * i], m.positions[3 * i + 1], m.positions[3 * i + 2]};
  };
  for (size_t t = 0; t < m.triangle_count(); ++t)
    for (int e = 0; e < 3; ++e) {
      auto a = at(m.indices[3 * t + size_t(e)]), b = at(m.indices[3 * t + size_t(e + 1) % 3]);
      ++uses[std::minmax(a, b)];
    }
  return uses;
}

TEST(SynthObjects, SubdividedBoxesStayClosedWithTheirVolume) {
  // The box and the checker block are subdivided for the surface pattern. Closed without cracks or T-junctions:
  // every edge (by position) lies on exactly two triangles, and the divergence volume is the box's.
  for (int id : {2, 7}) {
    const synth::SynthObject o = synth::make_object(id, 4);
    SCOPED_TRACE(o.name);
    EXPECT_GT(o.mesh.triangle_count(), synth::make_object(id, 4, false).mesh.triangle_count() * 4);
    size_t open = 0;
    for (const auto& [edge, n] : edge_uses(o.mesh)) open += n != 2;
    EXPECT_EQ(open, 0u);
    double volume = 0;
    const std::vector<Vec> v = vertices(o.mesh);
    for (size_t t = 0; t < o.mesh.triangle_count(); ++t) {
      const uint32_t* i = &o.mesh.indices[3 * t];
      volume += v[i[0]].dot(v[i[1]].cross(v[i[2]])) / 6;
    }
    const Vec size = o.info.size_m * 1e3;
    EXPECT_NEAR(volume, size.prod(), 1e-5 * size.prod());
  }
}

TEST(SynthObjects, SurfacePatternIsABrightnessFactorThatVariesOverEachFace) {
  // The plain box is one colour; the patterned one scales it per vertex by one factor in [0.45, 1] for all three
  // channels, and that factor varies across each of the six faces (each face: the vertices of one normal).
  for (uint64_t seed : {0u, 1u, 2u}) {
    const synth::SynthObject plain = synth::make_object(2, seed, false), patterned = synth::make_object(2, seed);
    SCOPED_TRACE(seed);
    const float* base = plain.mesh.colors.data();
    std::map<std::array<float, 3>, std::pair<float, float>> range_by_normal;
    for (size_t v = 0; v < patterned.mesh.vertex_count(); ++v) {
      const float f = patterned.mesh.colors[3 * v] / base[0];
      for (size_t k = 1; k < 3; ++k) ASSERT_NEAR(patterned.mesh.colors[3 * v + k] / base[k], f, 1e-5);
      ASSERT_GE(f, 0.45f - 1e-6f);
      ASSERT_LE(f, 1.0f + 1e-6f);
      const std::array<float, 3> n = {patterned.mesh.normals[3 * v], patterned.mesh.normals[3 * v + 1],
                                      patterned.mesh.normals[3 * v + 2]};
      auto [it, fresh] = range_by_normal.try_emplace(n, f, f);
      it->second = {std::min(it->second.first, f), std::max(it->second.second, f)};
    }
    ASSERT_EQ(range_by_normal.size(), 6u);
    for (const auto& [n, range] : range_by_normal) EXPECT_GT(range.second - range.first, 0.2f);
  }
}

}  // namespace
}  // namespace vkp
