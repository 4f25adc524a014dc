// data/ply.h on hand-written files: every vertex of the vertex element as stored (identical positions kept), in
// ascii and both binary byte orders, with other properties and elements around the vertices; malformed files give
// errors naming the file and what is wrong.
#include "data/ply.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <fstream>

#include "test_support.h"

namespace vkp {
namespace {

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

// Appends `v` in little- or big-endian byte order.
template <typename T>
void put(std::string& out, T v, bool big_endian) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  out.append(b, sizeof(T));
}

void expect_points(const std::vector<Eigen::Vector3d>& got, const std::vector<Eigen::Vector3d>& expected) {
  ASSERT_EQ(got.size(), expected.size());
  for (size_t i = 0; i < got.size(); ++i) EXPECT_TRUE(got[i] == expected[i]) << "vertex " << i << ": " << got[i].transpose();
}

// Vertex 2 repeats vertex 0: four points, as the file stores them.
const std::vector<Eigen::Vector3d> kPoints = {{0, 0, 0}, {1.5, -2, 3}, {0, 0, 0}, {-4.25, 0.5, 100}};

TEST(PlyTest, AsciiKeepsDuplicatesAndSkipsOtherPropertiesAndElements) {
  const std::string path = (std::filesystem::temp_directory_path() / "vkpose_ply_ascii.ply").string();
  // The face element (with a list) comes first; the vertices carry normals and a colour between x and y.
  write_bytes(path,
              "ply\r\nformat ascii 1.0\ncomment made by hand\nelement face 2\nproperty list uchar int vertex_indices\n"
              "element vertex 4\nproperty float x\nproperty uchar red\nproperty double y\nproperty float z\n"
              "property float nx\nend_header\n"
              "3 0 1 3\n3 1 2 3\n"
              "0 255 0 0 1\n1.5 7 -2 3 0\n\n+0 0 0.0 0e0 0\n-4.25 9 0.5 1e2 0\n");
  expect_points(data::read_ply_vertices(path), kPoints);
  std::filesystem::remove(path);
}

// The same vertices in binary: x double, y int16 after a list property, z float, an extra uchar; a face element
// before and one after. Little- and big-endian files must read the same.
std::string binary_ply(bool big_endian) {
  std::string s = fmt::format(
      "ply\nformat {} 1.0\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 4\n"
      "property double x\nproperty list uchar float texcoord\nproperty short y\nproperty float z\n"
      "property uchar alpha\nelement edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n",
      big_endian ? "binary_big_endian" : "binary_little_endian");
  put<uint8_t>(s, 3, big_endian);
  for (int32_t i : {0, 1, 3}) put(s, i, big_endian);
  const double ys[4] = {0, -2, 0, 0};  // y is a short here: whole numbers only
  const float zs[4] = {0, 3, 0, 100};
  const double xs[4] = {0, 1.5, 0, -4.25};
  for (int v = 0; v < 4; ++v) {
    put(s, xs[v], big_endian);
    put<uint8_t>(s, uint8_t(v % 2 * 2), big_endian);  // a list of 0 or 2 floats
    for (int k = 0; k < v % 2 * 2; ++k) put(s, 0.25f, big_endian);
    put(s, int16_t(ys[v]), big_endian);
    put(s, zs[v], big_endian);
    put<uint8_t>(s, 200, big_endian);
  }
  put<int32_t>(s, 0, big_endian), put<int32_t>(s, 1, big_endian);
  return s;
}

TEST(PlyTest, BinaryLittleAndBigEndianWithAnyScalarTypes) {
  const std::vector<Eigen::Vector3d> expected = {{0, 0, 0}, {1.5, -2, 3}, {0, 0, 0}, {-4.25, 0, 100}};
  for (bool big : {false, true}) {
    SCOPED_TRACE(big ? "big endian" : "little endian");
    const std::string path = (std::filesystem::temp_directory_path() / "vkpose_ply_binary.ply").string();
    write_bytes(path, binary_ply(big));
    expect_points(data::read_ply_vertices(path), expected);
    std::filesystem::remove(path);
  }
}

class PlyErrorTest : public test::TempDirTest {
 protected:
  // Reading `bytes` fails with an error naming the file and each of `parts`.
  void expect_refused(const std::string& bytes, std::vector<std::string> parts) {
    write_bytes(path("bad.ply"), bytes);
    parts.push_back("bad.ply");
    test::expect_error([&] { data::read_ply_vertices(path("bad.ply")); }, parts);
  }
};

TEST_F(PlyErrorTest, MalformedFilesNameTheFileAndTheProblem) {
  const std::string ascii_header =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  // Ascii: one vertex line short of the header's count; a token that is no number (line 9); a short line.
  expect_refused(ascii_header + "0 0 0\n1 1 1\n", {"ends after line 9", "element 'vertex'", "2 of the header's 3"});
  expect_refused(ascii_header + "0 0 0\n1 1 1\n2 x2 2\n", {"bad.ply:10:", "'x2' is not a number", "property 'y'"});
  expect_refused(ascii_header + "0 0 0\n1 1\n2 2 2\n", {"bad.ply:9:", "2 values on the line"});
  expect_refused(ascii_header + "0 0 0 7\n1 1 1\n2 2 2\n", {"bad.ply:8:", "4 values on the line, its properties take 3"});
  // Binary: truncated inside the vertices (fixed-size records: the header's size against the file's).
  const std::string little = binary_ply(false);
  const size_t header_end = little.find("end_header\n") + 11;
  expect_refused(little.substr(0, header_end + 13 + 20),
                 {"binary data ends inside element 'vertex'", "the header's counts need more data"});
  std::string fixed = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                      "property float z\nend_header\n";
  for (int i = 0; i < 6; ++i) put(fixed, float(i), false);
  expect_refused(fixed, {"element 'vertex' has 3 entries of 12 bytes in its header", "36 bytes", "the file has 24"});
  // The header itself.
  expect_refused("plx\n", {"not a PLY file"});
  expect_refused("ply\nformat ascii 1.0\nelement vertex three\n", {"bad.ply:3:", "not a whole number"});
  expect_refused("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
                 {"no property 'z'"});
  expect_refused("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\n", {"bad.ply:4:", "unknown property type"});
  expect_refused("ply\nformat ascii 1.0\nelement face 0\nend_header\n", {"no element 'vertex'"});
  expect_refused("ply\nformat ascii 1.0\nelement vertex 0\n", {"no end_header"});
  test::expect_error([&] { data::read_ply_vertices(path("missing.ply")); }, {"missing.ply", "cannot open"});
}

}  // namespace
}  // namespace vkp
