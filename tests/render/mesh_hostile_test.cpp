// Malformed meshes (render/ply_check.h): each is an Error naming the file and what is wrong, never a crash, a hang
// or a silently different mesh. One test per finding of the hostile-input review (assimp 5.2 alone aborted,
// crashed, looped or returned a wrong mesh on each), on files written by save_ply or by hand and then cut, flipped
// or edited; the valid files they come from load as controls.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "render/mesh.h"
#include "test_support.h"

namespace vkp::test {
namespace {

// A tetrahedron as an ascii PLY: header lines 1-9, vertices on lines 10-13, faces on lines 14-17.
std::string tetra_header(size_t vertices, size_t faces) {
  return fmt::format(
      "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n"
      "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
      vertices, faces);
}
const std::string kTetraVertices = "0 0 0\n10 0 0\n0 10 0\n0 0 10\n";
const std::string kTetraFaces = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

class MeshHostile : public TempDirTest {
 protected:
  // The bumpy sphere (42 vertices, 80 triangles) as save_ply writes it: x y z, normals and colours, that is 27
  // bytes per binary vertex, then 13 per triangle (a uchar count and three ints).
  static constexpr size_t kVertexBytes = 27, kFaceBytes = 13;
  void SetUp() override {
    TempDirTest::SetUp();
    sphere_ = make_bumpy_sphere(1, 80, 0.1, 3);
  }

  std::string write(const std::string& name, const std::string& bytes) const {
    std::ofstream(path(name), std::ios::binary) << bytes;
    return path(name);
  }
  std::string saved(const Mesh& mesh, bool binary) const {
    save_ply(mesh, path("saved.ply"), binary);
    std::ifstream in(path("saved.ply"), std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  static size_t body_start(const std::string& bytes) { return bytes.find("end_header\n") + 11; }
  // Byte offsets in the binary sphere.
  size_t face_at(const std::string& bytes, size_t f) const {
    return body_start(bytes) + sphere_.vertex_count() * kVertexBytes + f * kFaceBytes;
  }
  size_t vertex_at(const std::string& bytes, size_t v) const { return body_start(bytes) + v * kVertexBytes; }

  Mesh sphere_;
};

TEST_F(MeshHostile, ValidPlyFilesStillLoadWithTheirCounts) {
  // The extra vertex properties as save_ply writes them: normals, colours and texture coordinates.
  Mesh textured = sphere_;
  for (size_t v = 0; v < textured.vertex_count(); ++v)
    textured.uvs.insert(textured.uvs.end(), {0.25f + 0.5f * float(v % 2), 0.125f * float(v % 8)});
  for (bool binary : {false, true}) {
    SCOPED_TRACE(binary ? "binary" : "ascii");
    const std::string file = write(binary ? "binary.ply" : "ascii.ply", saved(textured, binary));
    const Mesh m = load_mesh(file);
    EXPECT_EQ(m.vertex_count(), 42u);
    EXPECT_EQ(m.triangle_count(), 80u);
    EXPECT_EQ(m.normals.size(), 3 * m.vertex_count());
    EXPECT_EQ(m.colors.size(), 3 * m.vertex_count());
    ASSERT_EQ(m.uvs.size(), 2 * m.vertex_count());
    // Each vertex keeps its uv (assimp may reorder the vertices; their positions tell them apart).
    auto apart = [&](size_t v, size_t w) {
      double d = 0;
      for (size_t a = 0; a < 3; ++a) d += std::abs(m.positions[3 * v + a] - textured.positions[3 * w + a]);
      return d;
    };
    for (size_t v = 0; v < m.vertex_count(); ++v) {
      size_t w = 0;
      while (w < textured.vertex_count() && apart(v, w) > 1e-3) ++w;
      ASSERT_LT(w, textured.vertex_count()) << v;
      EXPECT_NEAR(m.uvs[2 * v], textured.uvs[2 * w], 1e-6) << v;
      EXPECT_NEAR(m.uvs[2 * v + 1], textured.uvs[2 * w + 1], 1e-6) << v;
    }
  }
  const Mesh tetra = load_mesh(write("tetra.ply", tetra_header(4, 4) + kTetraVertices + kTetraFaces));
  EXPECT_EQ(tetra.vertex_count(), 4u);
  EXPECT_EQ(tetra.triangle_count(), 4u);
}

// Review: SIGABRT (an ai_assert in assimp's triangulation): the third vertex line was read as a face.
TEST_F(MeshHostile, AsciiHeaderDeclaringFewerVerticesThanTheBodyHolds) {
  const std::string file = write("extra_vertex.ply", tetra_header(2, 1) + "0 0 0\n10 0 0\n0 10 0\n3 0 1 2\n");
  expect_error([&] { load_mesh(file); }, {file, "declares 3 entries (2 vertex, 1 face)", "ascii body holds 4 lines"});
}

// Review: SIGSEGV.
TEST_F(MeshHostile, AsciiNegativeFaceIndex) {
  const std::string file =
      write("negative.ply", tetra_header(4, 4) + kTetraVertices + "3 0 2 1\n3 0 1 3\n3 0 -1 2\n3 1 2 3\n");
  expect_error([&] { load_mesh(file); }, {file, "face 2 index -1 out of range [0, 4)", "line 16"});
}

// Review: SIGSEGV on each.
TEST_F(MeshHostile, BinaryCutInHalfOrOneByteShort) {
  const std::string bytes = saved(sphere_, true);
  const size_t body = body_start(bytes), need = 42 * kVertexBytes + 80 * kFaceBytes;
  ASSERT_EQ(bytes.size(), body + need);
  for (size_t size : {bytes.size() / 2, bytes.size() - 1}) {
    const std::string file = write(fmt::format("cut_{}.ply", size), bytes.substr(0, size));
    expect_error([&] { load_mesh(file); },
                 {file, fmt::format("binary body is {} bytes", size - body), fmt::format("need at least {}", need)});
  }
}

// Review: SIGSEGV. Flipped index bytes give an index out of range, a flipped count byte a face too long.
TEST_F(MeshHostile, BinaryFlippedFaceBytes) {
  const std::string bytes = saved(sphere_, true);
  std::string flipped = bytes;
  const size_t second_index = face_at(bytes, 7) + 1 + 4;
  for (size_t i = 0; i < 4; ++i) flipped[second_index + i] = char(~flipped[second_index + i]);
  const int32_t was = int32_t(sphere_.indices[3 * 7 + 1]);
  std::string file = write("flipped_index.ply", flipped);
  expect_error([&] { load_mesh(file); }, {file, fmt::format("face 7 index {} out of range [0, 42)", ~was)});

  flipped = bytes;
  flipped[face_at(bytes, 7)] = char(~flipped[face_at(bytes, 7)]);
  file = write("flipped_count.ply", flipped);
  expect_error([&] { load_mesh(file); }, {file, "face 7 lists 252 corners; 3 to 64 are accepted"});

  flipped = bytes;
  for (size_t i = face_at(bytes, 20) + 5; i < face_at(bytes, 20) + 5 + 40; ++i) flipped[i] = char(~flipped[i]);
  file = write("flipped_run.ply", flipped);
  expect_error([&] { load_mesh(file); }, {file, "face 20 index"});
}

// Review: assimp looped forever at 100% CPU. The checker refuses the file before assimp sees it, so a regression
// would show as a failed expectation here, not as a hang.
TEST_F(MeshHostile, BinaryCutInsideItsHeader) {
  const std::string bytes = saved(sphere_, true);
  for (size_t size : {size_t(40), body_start(bytes) - 1}) {
    const std::string file = write(fmt::format("header_cut_{}.ply", size), bytes.substr(0, size));
    expect_error([&] { load_mesh(file); },
                 {file, "header not terminated by end_header", fmt::format("the file ends after {} bytes", size)});
  }
  // A header of endless comments is refused after 64 KiB.
  std::string comments = "ply\nformat binary_little_endian 1.0\n";
  while (comments.size() < 70000) comments += "comment padding padding padding padding\n";
  const std::string file = write("endless_header.ply", comments + bytes.substr(body_start(bytes) - 11));
  expect_error([&] { load_mesh(file); }, {file, "header not terminated by end_header within its first 64 KiB"});
}

// Review: accepted as "1 vertices, 99 triangles".
TEST_F(MeshHostile, AsciiCutMidVertex) {
  const std::string whole = tetra_header(4, 4) + kTetraVertices + kTetraFaces;
  const std::string file = write("cut_vertex.ply", whole.substr(0, whole.find("10 0 0") + 4));
  expect_error([&] { load_mesh(file); }, {file, "declares 8 entries (4 vertex, 4 face)", "ascii body holds 2 lines"});
}

// Review: accepted with 254 triangles.
TEST_F(MeshHostile, FaceListCount255WithThreeIndices) {
  std::string file =
      write("count255.ply", tetra_header(4, 4) + kTetraVertices + "3 0 2 1\n255 0 1 3\n3 0 3 2\n3 1 2 3\n");
  expect_error([&] { load_mesh(file); }, {file, "face 1 lists 255 corners; 3 to 64 are accepted", "line 15"});
  std::string bytes = saved(sphere_, true);
  bytes[face_at(bytes, 3)] = char(255);
  file = write("count255_binary.ply", bytes);
  expect_error([&] { load_mesh(file); }, {file, "face 3 lists 255 corners", fmt::format("byte {}", face_at(bytes, 3))});
}

// Review: accepted with the face silently dropped.
TEST_F(MeshHostile, FaceIndexPastTheVertexCount) {
  std::string file =
      write("past_end.ply", tetra_header(4, 4) + kTetraVertices + "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 4\n");
  expect_error([&] { load_mesh(file); }, {file, "face 3 index 4 out of range [0, 4)", "line 17"});
  std::string bytes = saved(sphere_, true);
  const int32_t past = 42;
  std::memcpy(&bytes[face_at(bytes, 11) + 1 + 8], &past, 4);
  file = write("past_end_binary.ply", bytes);
  expect_error([&] { load_mesh(file); }, {file, "face 11 index 42 out of range [0, 42)"});
}

// Review: accepted.
TEST_F(MeshHostile, NanOrInfiniteVertexCoordinates) {
  const std::string faces = kTetraFaces;
  std::string file = write("nan.ply", tetra_header(4, 4) + "0 0 0\n10 0 0\n0 nan 0\n0 0 10\n" + faces);
  expect_error([&] { load_mesh(file); }, {file, "vertex 2 coordinate y is NaN", "line 12"});
  for (const char* inf : {"inf", "-inf", "1e39"}) {
    file = write("inf.ply", tetra_header(4, 4) + fmt::format("0 0 0\n10 0 0\n0 10 0\n0 0 {}\n", inf) + faces);
    SCOPED_TRACE(inf);
    expect_error([&] { load_mesh(file); }, {file, "vertex 3"});
  }
  file = write("inf.ply", tetra_header(4, 4) + "0 0 0\n10 0 0\n0 10 0\n0 0 -inf\n" + faces);
  expect_error([&] { load_mesh(file); }, {file, "vertex 3 coordinate z is infinite"});

  std::string bytes = saved(sphere_, true);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  std::memcpy(&bytes[vertex_at(bytes, 5)], &nan, 4);
  file = write("nan_binary.ply", bytes);
  expect_error([&] { load_mesh(file); }, {file, "vertex 5 coordinate x is NaN"});
  bytes = saved(sphere_, true);
  std::memcpy(&bytes[vertex_at(bytes, 9) + 12], &inf, 4);  // the normal
  file = write("inf_normal_binary.ply", bytes);
  expect_error([&] { load_mesh(file); }, {file, "vertex 9 property 'nx' is infinite"});

  // Other formats are checked after assimp, before it joins identical vertices (which would merge a NaN one).
  file = write("nan.obj", "v 0 0 0\nv 10 0 0\nv nan 10 0\nf 1 2 3\n");
  expect_error([&] { load_mesh(file); }, {file, "is not finite"});
  file = write("inf.obj", "v 0 0 0\nv 10 0 0\nv 0 inf 0\nf 1 2 3\n");
  expect_error([&] { load_mesh(file); }, {file, "is not finite"});
}

// assimp takes the end of a last line without a line end from the line before it ("3 0 1 2" after "3 0 10 11"
// read as "3 0 1 211"); load_mesh hands it the line end.
TEST_F(MeshHostile, AsciiWithoutFinalLineEndKeepsItsLastFace) {
  std::string vertices;
  for (int v = 0; v < 12; ++v) vertices += fmt::format("{} {} {}\n", v, v * v, 1);
  const Mesh m = load_mesh(write("no_line_end.ply", tetra_header(12, 2) + vertices + "3 0 10 11\n3 0 1 2"));
  ASSERT_EQ(m.triangle_count(), 2u);
  const int want[2][3] = {{0, 10, 11}, {0, 1, 2}};
  for (int t = 0; t < 2; ++t)
    for (int k = 0; k < 3; ++k) EXPECT_EQ(m.positions[3 * m.indices[3 * t + k]], float(want[t][k])) << t << " " << k;
}

// Blank lines shift assimp's ascii entries (a "\r\n" one is read as an entry of zeros); trailing bytes are refused.
TEST_F(MeshHostile, BlankLinesAndTrailingBytes) {
  const std::string lf = tetra_header(4, 4) + "0 0 0\n10 0 0\n\n0 10 0\n0 0 10\n" + kTetraFaces;
  std::string crlf;
  for (char c : lf) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  for (const std::string& text : {lf, crlf}) {
    const std::string file = write("blank.ply", text);
    expect_error([&] { load_mesh(file); }, {file, "ascii body line 12 is blank"});
  }
  std::string file;
  // Blank lines at the end are harmless.
  EXPECT_EQ(
      load_mesh(write("blank_end.ply", tetra_header(4, 4) + kTetraVertices + kTetraFaces + "\n \n")).triangle_count(),
      4u);
  file = write("trailing.ply", saved(sphere_, true) + "junk");
  expect_error([&] { load_mesh(file); }, {file, "4 trailing bytes"});
  file = write("trailing_ascii.ply", tetra_header(4, 4) + kTetraVertices + kTetraFaces + "3 0 1 2\n");
  expect_error([&] { load_mesh(file); }, {file, "ascii body holds 9 lines"});
}

// Found while checking that assimp reads every accepted file as the checker does: assimp 5.2 drops the properties
// after a comment inside an element's property list, reads the count of an element it does not know by name as 0,
// and skips a "\n" that begins a binary body.
TEST_F(MeshHostile, LayoutsAssimpMisreadsAreRefusedOrMadeSafe) {
  const std::string vertex_header =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\ncomment here\nproperty float y\nproperty float z\n"
      "element face 4\nproperty list uchar int vertex_indices\nend_header\n";
  std::string file = write("comment_inside.ply", vertex_header + kTetraVertices + kTetraFaces);
  expect_error([&] { load_mesh(file); }, {file, "header line 6", "inside element 'vertex'"});
  // Comments and obj_info lines elsewhere are harmless.
  const std::string noted =
      "ply\nformat ascii 1.0\ncomment a\nobj_info b\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\ncomment c\nelement face 4\nproperty list uchar int vertex_indices\nobj_info d\nend_header\n";
  EXPECT_EQ(load_mesh(write("noted.ply", noted + kTetraVertices + kTetraFaces)).triangle_count(), 4u);

  const std::string camera = "element camera 1\nproperty float focal\n";
  std::string header = tetra_header(4, 4);
  header.insert(header.find("element vertex"), camera);
  file = write("camera_first.ply", header + "500\n" + kTetraVertices + kTetraFaces);
  expect_error([&] { load_mesh(file); }, {file, "element 'camera' must follow the vertices and faces"});
  header = tetra_header(4, 4);
  header.insert(header.find("end_header"), camera);
  EXPECT_EQ(load_mesh(write("camera_last.ply", header + kTetraVertices + kTetraFaces + "500\n")).triangle_count(), 4u);

  // A first vertex whose first byte is 0x0a: assimp alone would shift the whole body by a byte.
  Mesh m = sphere_;
  uint32_t bits = 0;
  std::memcpy(&bits, &m.positions[0], 4);
  bits = (bits & ~0xffu) | 0x0au;
  std::memcpy(&m.positions[0], &bits, 4);
  const std::string bytes = saved(m, true);
  ASSERT_EQ(bytes[body_start(bytes)], '\n');
  const Mesh got = load_mesh(write("newline_first.ply", bytes));
  EXPECT_EQ(got.positions, m.positions);
  EXPECT_EQ(got.indices, m.indices);
}

// assimp picks its PLY reader by the first bytes too, so a PLY under another name is checked all the same.
TEST_F(MeshHostile, PlyIsKnownByItsFirstLineNotOnlyItsName) {
  const std::string file =
      write("negative.model", tetra_header(4, 4) + kTetraVertices + "3 0 2 1\n3 0 1 3\n3 0 -1 2\n3 1 2 3\n");
  expect_error([&] { load_mesh(file); }, {file, "face 2 index -1 out of range [0, 4)"});
  EXPECT_EQ(load_mesh(write("tetra.model", tetra_header(4, 4) + kTetraVertices + kTetraFaces)).triangle_count(), 4u);
  // And a file named .ply that is not one is refused as such.
  const std::string obj = write("not_a.ply", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  expect_error([&] { load_mesh(obj); }, {obj, "not a PLY file"});
}

}  // namespace
}  // namespace vkp::test
