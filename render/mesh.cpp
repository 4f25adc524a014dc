#include "render/mesh.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <array>
#include <assimp/Importer.hpp>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "render/ply_check.h"
#include "runtime/error.h"
#include "runtime/random.h"

namespace vkp {

namespace fs = std::filesystem;

void Mesh::validate() const {
  if (positions.size() % 3) fail("mesh '{}': {} position values are not whole vertices", name, positions.size());
  size_t v = vertex_count();
  if (v == 0) fail("mesh '{}' has no vertices", name);
  if (indices.empty()) fail("mesh '{}' has no triangles", name);
  if (indices.size() % 3) fail("mesh '{}': {} indices are not whole triangles", name, indices.size());
  if (!normals.empty() && normals.size() != 3 * v)
    fail("mesh '{}': {} normal values for {} vertices", name, normals.size(), v);
  if (!colors.empty() && colors.size() != 3 * v)
    fail("mesh '{}': {} colour values for {} vertices", name, colors.size(), v);
  if (!uvs.empty() && uvs.size() != 2 * v) fail("mesh '{}': {} uv values for {} vertices", name, uvs.size(), v);
  if (!texture.empty() && size_t(texture.width) * size_t(texture.height) != texture.rgba.size())
    fail("mesh '{}': texture of {}x{} has {} texels", name, texture.width, texture.height, texture.rgba.size());
  for (size_t i = 0; i < indices.size(); ++i)
    if (indices[i] >= v) fail("mesh '{}': triangle {} uses vertex {} of {}", name, i / 3, indices[i], v);
}

void Mesh::bounding_center(double center[3]) const {
  for (int a = 0; a < 3; ++a) {
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = a; i < positions.size(); i += 3)
      lo = std::min(lo, double(positions[i])), hi = std::max(hi, double(positions[i]));
    center[a] = positions.empty() ? 0.0 : 0.5 * (lo + hi);
  }
}

double Mesh::bounding_radius() const {
  double r2 = 0;
  for (int a = 0; a < 3; ++a) {
    double lo = INFINITY, hi = -INFINITY;
    for (size_t i = a; i < positions.size(); i += 3)
      lo = std::min(lo, double(positions[i])), hi = std::max(hi, double(positions[i]));
    if (!positions.empty()) r2 += 0.25 * (hi - lo) * (hi - lo);
  }
  return std::sqrt(r2);
}

namespace {

Texture texture_from_image(const cv::Mat& image) {
  cv::Mat rgba;
  if (image.channels() == 1)
    cv::cvtColor(image, rgba, cv::COLOR_GRAY2RGBA);
  else if (image.channels() == 3)
    cv::cvtColor(image, rgba, cv::COLOR_BGR2RGBA);
  else
    cv::cvtColor(image, rgba, cv::COLOR_BGRA2RGBA);
  if (rgba.depth() != CV_8U) rgba.convertTo(rgba, CV_8UC4, rgba.depth() == CV_16U ? 1.0 / 257.0 : 255.0);
  Texture t;
  t.width = rgba.cols;
  t.height = rgba.rows;
  t.rgba.resize(size_t(t.width) * size_t(t.height));
  for (int y = 0; y < t.height; ++y)
    std::memcpy(&t.rgba[size_t(y) * size_t(t.width)], rgba.ptr(y), size_t(t.width) * 4);
  return t;
}

Texture load_texture(const aiScene* scene, const aiString& ref, const std::string& mesh_path) {
  std::string name = ref.C_Str();
  if (const aiTexture* embedded = scene->GetEmbeddedTexture(name.c_str())) {
    if (embedded->mHeight == 0) {  // a compressed image file held in memory
      cv::Mat bytes(1, int(embedded->mWidth), CV_8U, embedded->pcData);
      cv::Mat image = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
      if (image.empty()) fail("mesh '{}': its embedded texture '{}' cannot be decoded", mesh_path, name);
      return texture_from_image(image);
    }
    Texture t;  // raw BGRA8 texels
    t.width = int(embedded->mWidth);
    t.height = int(embedded->mHeight);
    for (unsigned i = 0; i < embedded->mWidth * embedded->mHeight; ++i) {
      const aiTexel& p = embedded->pcData[i];
      t.rgba.push_back(uint32_t(p.r) | uint32_t(p.g) << 8 | uint32_t(p.b) << 16 | uint32_t(p.a) << 24);
    }
    return t;
  }
  std::replace(name.begin(), name.end(), '\\', '/');
  fs::path file = fs::path(name).is_absolute() ? fs::path(name) : fs::path(mesh_path).parent_path() / name;
  cv::Mat image = cv::imread(file.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) fail("mesh '{}': its texture '{}' cannot be read", mesh_path, file.string());
  return texture_from_image(image);
}

bool has_ply_extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return ext == ".ply";
}

std::string read_head(const std::string& path, size_t n) {
  std::ifstream in(path, std::ios::binary);
  std::string head(n, '\0');
  in.read(head.data(), std::streamsize(n));
  head.resize(size_t(std::max<std::streamsize>(in.gcount(), 0)));
  return head;
}

std::string read_bytes(const std::string& path) {
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);
  std::ifstream in(path, std::ios::binary);
  if (ec || !in) fail("mesh '{}': cannot open the file", path);
  std::string bytes(size, '\0');
  in.read(bytes.data(), std::streamsize(size));
  if (in.gcount() != std::streamsize(size)) fail("mesh '{}': reading the file failed", path);
  return bytes;
}

bool finite(const aiVector3D& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

// Not every assimp importer checks what it makes: an index past its mesh's vertices or a NaN would reach the
// renderer. Checked per assimp mesh, before they are merged, after which a bad index of one could point into the
// next one's vertices.
void check_imported(const std::string& path, unsigned m, const aiMesh* in) {
  const unsigned n = in->mNumVertices;
  if ((n > 0 && !in->mVertices) || (in->mNumFaces > 0 && !in->mFaces))
    fail("mesh '{}': assimp's mesh {} lacks its vertex or face arrays", path, m);
  for (unsigned i = 0; i < n; ++i) {
    const aiVector3D& p = in->mVertices[i];
    if (!finite(p)) fail("mesh '{}': vertex {} of part {} is not finite ({} {} {})", path, i, m, p.x, p.y, p.z);
    if (in->mNormals && !finite(in->mNormals[i]))
      fail("mesh '{}': vertex {} of part {} has a non-finite normal", path, i, m);
    const aiColor4D* c = in->mColors[0] ? &in->mColors[0][i] : nullptr;
    if (c && !(std::isfinite(c->r) && std::isfinite(c->g) && std::isfinite(c->b)))
      fail("mesh '{}': vertex {} of part {} has a non-finite colour", path, i, m);
    const aiVector3D* uv = in->mTextureCoords[0] ? &in->mTextureCoords[0][i] : nullptr;
    if (uv && !(std::isfinite(uv->x) && std::isfinite(uv->y)))
      fail("mesh '{}': vertex {} of part {} has a non-finite texture coordinate", path, i, m);
  }
  for (unsigned f = 0; f < in->mNumFaces; ++f) {
    const aiFace& face = in->mFaces[f];
    if (face.mNumIndices > 0 && !face.mIndices) fail("mesh '{}': face {} of part {} lacks its indices", path, f, m);
    for (unsigned k = 0; k < face.mNumIndices; ++k)
      if (face.mIndices[k] >= n)
        fail("mesh '{}': face {} of part {} index {} out of range [0, {})", path, f, m, face.mIndices[k], n);
  }
}

// assimp triangulates a face of n corners into n - 2 triangles and joining vertices only merges them, so other
// counts mean it read the file otherwise than the checker did.
void check_against_ply(const std::string& path, const Mesh& mesh, const PlySummary& ply) {
  if (mesh.triangle_count() != ply.triangle_count)
    fail("mesh '{}': assimp made {} triangles of the file's {} faces, which triangulate to {}", path,
         mesh.triangle_count(), ply.face_count, ply.triangle_count);
  if (mesh.vertex_count() > ply.vertex_count)
    fail("mesh '{}': assimp made {} vertices of the file's {}", path, mesh.vertex_count(), ply.vertex_count);
}

}  // namespace

Mesh load_mesh(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) fail("mesh '{}': no such file", path);
  if (fs::file_size(path, ec) == 0) fail("mesh '{}': the file is empty", path);
  Assimp::Importer importer;
  const aiScene* scene = nullptr;
  // assimp picks its PLY reader by the name or by the first bytes, and that reader trusts the file (ply_check.h):
  // such a file is checked in full, then read by assimp from memory, so that it reads exactly the checked bytes.
  std::optional<PlySummary> ply;
  std::string bytes;
  if (has_ply_extension(path) || looks_like_ply(read_head(path, 3))) {
    bytes = read_bytes(path);
    ply = check_ply(path, bytes);
    // Without a final line end assimp takes the rest of the last line from the line before it; and it skips a
    // "\n" that begins a binary body, so such a body gets one more to skip.
    if (!ply->binary && bytes.back() != '\n') bytes += '\n';
    if (ply->binary && bytes.size() > ply->body_offset && bytes[ply->body_offset] == '\n')
      bytes.insert(ply->body_offset, 1, '\n');
    scene = importer.ReadFileFromMemory(bytes.data(), bytes.size(), 0, "ply");
  } else {
    scene = importer.ReadFile(path, 0);
  }
  if (!scene || !scene->mRootNode) fail("mesh '{}' cannot be read: {}", path, importer.GetErrorString());
  // Checked before the post-processing too: triangulation would follow a bad index, and joining identical
  // vertices would merge a NaN vertex into another one unseen.
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) check_imported(path, m, scene->mMeshes[m]);
  scene = importer.ApplyPostProcessing(aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                                       aiProcess_PreTransformVertices);
  if (!scene || !scene->mRootNode) fail("mesh '{}' cannot be processed: {}", path, importer.GetErrorString());

  Mesh mesh;
  mesh.name = path;
  bool all_normals = true, all_colors = true, all_uvs = true;
  std::string texture_ref;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* in = scene->mMeshes[m];
    if (!(in->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
    all_normals = all_normals && in->HasNormals();
    all_colors = all_colors && in->HasVertexColors(0);
    all_uvs = all_uvs && in->HasTextureCoords(0);
    if (in->HasTextureCoords(0) && scene->mMaterials && in->mMaterialIndex < scene->mNumMaterials) {
      aiString ref;
      if (scene->mMaterials[in->mMaterialIndex]->GetTexture(aiTextureType_DIFFUSE, 0, &ref) == AI_SUCCESS) {
        if (!texture_ref.empty() && texture_ref != ref.C_Str())
          fail("mesh '{}' uses several textures ('{}', '{}'); the renderer takes one per mesh", path, texture_ref,
               ref.C_Str());
        if (texture_ref.empty()) mesh.texture = load_texture(scene, ref, path);
        texture_ref = ref.C_Str();
      }
    }
  }
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* in = scene->mMeshes[m];
    if (!(in->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
    check_imported(path, m, in);  // again, as the post-processing left it
    uint32_t base = uint32_t(mesh.vertex_count());
    for (unsigned i = 0; i < in->mNumVertices; ++i) {
      mesh.positions.insert(mesh.positions.end(), {in->mVertices[i].x, in->mVertices[i].y, in->mVertices[i].z});
      if (all_normals)
        mesh.normals.insert(mesh.normals.end(), {in->mNormals[i].x, in->mNormals[i].y, in->mNormals[i].z});
      if (all_colors) {
        const aiColor4D& c = in->mColors[0][i];
        mesh.colors.insert(mesh.colors.end(), {c.r, c.g, c.b});
      }
      if (all_uvs) mesh.uvs.insert(mesh.uvs.end(), {in->mTextureCoords[0][i].x, in->mTextureCoords[0][i].y});
    }
    for (unsigned f = 0; f < in->mNumFaces; ++f) {
      const aiFace& face = in->mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines of a mixed mesh
      for (int k = 0; k < 3; ++k) mesh.indices.push_back(base + face.mIndices[k]);
    }
  }
  if (mesh.indices.empty()) fail("mesh '{}' has no faces (a point cloud?); the renderer needs triangles", path);
  if (ply) check_against_ply(path, mesh, *ply);
  if (mesh.uvs.empty()) mesh.texture = {};
  mesh.validate();
  return mesh;
}

namespace {

uint8_t to_byte(float v) { return uint8_t(std::lround(std::clamp(v, 0.0f, 1.0f) * 255.0f)); }

template <typename T>
void put(std::ofstream& out, T value) {
  out.write(reinterpret_cast<const char*>(&value), sizeof(T));
}

}  // namespace

void save_ply(const Mesh& mesh, const std::string& path, bool binary) {
  mesh.validate();
  std::ofstream out(path, std::ios::binary);
  if (!out) fail("save_ply: cannot write '{}'", path);
  const bool normals = !mesh.normals.empty(), colors = !mesh.colors.empty(), uvs = !mesh.uvs.empty();
  out << "ply\nformat " << (binary ? "binary_little_endian" : "ascii") << " 1.0\n";
  out << "element vertex " << mesh.vertex_count() << "\nproperty float x\nproperty float y\nproperty float z\n";
  if (normals) out << "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors) out << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (uvs) out << "property float texture_u\nproperty float texture_v\n";
  out << "element face " << mesh.triangle_count() << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    if (binary) {
      for (int a = 0; a < 3; ++a) put(out, mesh.positions[3 * v + a]);
      if (normals)
        for (int a = 0; a < 3; ++a) put(out, mesh.normals[3 * v + a]);
      if (colors)
        for (int a = 0; a < 3; ++a) put(out, to_byte(mesh.colors[3 * v + a]));
      if (uvs)
        for (int a = 0; a < 2; ++a) put(out, mesh.uvs[2 * v + a]);
    } else {
      out << fmt::format("{} {} {}", mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]);
      if (normals)
        out << fmt::format(" {} {} {}", mesh.normals[3 * v], mesh.normals[3 * v + 1], mesh.normals[3 * v + 2]);
      if (colors)
        out << fmt::format(" {} {} {}", to_byte(mesh.colors[3 * v]), to_byte(mesh.colors[3 * v + 1]),
                           to_byte(mesh.colors[3 * v + 2]));
      if (uvs) out << fmt::format(" {} {}", mesh.uvs[2 * v], mesh.uvs[2 * v + 1]);
      out << "\n";
    }
  }
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    if (binary) {
      put(out, uint8_t(3));
      for (int k = 0; k < 3; ++k) put(out, int32_t(mesh.indices[3 * t + k]));
    } else {
      out << fmt::format("3 {} {} {}\n", mesh.indices[3 * t], mesh.indices[3 * t + 1], mesh.indices[3 * t + 2]);
    }
  }
  if (!out) fail("save_ply: writing '{}' failed", path);
}

void save_obj(const Mesh& mesh, const std::string& path) {
  mesh.validate();
  fs::path obj(path);
  std::string stem = obj.stem().string();
  std::ofstream out(path);
  if (!out) fail("save_obj: cannot write '{}'", path);
  const bool normals = !mesh.normals.empty(), uvs = !mesh.uvs.empty(), textured = uvs && !mesh.texture.empty();
  if (textured) {
    std::string texture_name = stem + "_texture.png";
    std::ofstream mtl(obj.parent_path() / (stem + ".mtl"));
    mtl << "newmtl surface\nKd 1 1 1\nmap_Kd " << texture_name << "\n";
    cv::Mat rgba(mesh.texture.height, mesh.texture.width, CV_8UC4, const_cast<uint32_t*>(mesh.texture.rgba.data()));
    cv::Mat bgra;
    cv::cvtColor(rgba, bgra, cv::COLOR_RGBA2BGRA);
    if (!cv::imwrite((obj.parent_path() / texture_name).string(), bgra))
      fail("save_obj: cannot write the texture of '{}'", path);
    out << "mtllib " << stem << ".mtl\nusemtl surface\n";
  }
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    out << fmt::format("v {} {} {}\n", mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]);
    if (uvs) out << fmt::format("vt {} {}\n", mesh.uvs[2 * v], mesh.uvs[2 * v + 1]);
    if (normals)
      out << fmt::format("vn {} {} {}\n", mesh.normals[3 * v], mesh.normals[3 * v + 1], mesh.normals[3 * v + 2]);
  }
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    out << "f";
    for (int k = 0; k < 3; ++k) {
      uint32_t i = mesh.indices[3 * t + k] + 1;
      if (uvs && normals)
        out << fmt::format(" {}/{}/{}", i, i, i);
      else if (uvs)
        out << fmt::format(" {}/{}", i, i);
      else if (normals)
        out << fmt::format(" {}//{}", i, i);
      else
        out << " " << i;
    }
    out << "\n";
  }
  if (!out) fail("save_obj: writing '{}' failed", path);
}

namespace {

void compute_vertex_normals(Mesh& mesh) {
  mesh.normals.assign(mesh.positions.size(), 0.0f);
  std::vector<double> acc(mesh.positions.size(), 0.0);
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    const uint32_t* i = &mesh.indices[3 * t];
    double p[3][3];
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) p[k][a] = mesh.positions[3 * i[k] + a];
    double e1[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
    double e2[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
    double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) acc[3 * i[k] + a] += n[a];  // area-weighted
  }
  for (size_t v = 0; v < mesh.vertex_count(); ++v) {
    double len = std::sqrt(acc[3 * v] * acc[3 * v] + acc[3 * v + 1] * acc[3 * v + 1] + acc[3 * v + 2] * acc[3 * v + 2]);
    for (int a = 0; a < 3; ++a) mesh.normals[3 * v + a] = float(len > 0 ? acc[3 * v + a] / len : 0.0);
  }
}

}  // namespace

Mesh make_bumpy_sphere(int subdivisions, double radius, double bump, uint64_t seed) {
  if (subdivisions < 0 || subdivisions > 8) fail("make_bumpy_sphere: {} subdivisions (0..8 allowed)", subdivisions);
  // The icosahedron, then each triangle split in four with the midpoints pushed onto the unit sphere.
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<std::array<double, 3>> dirs = {{-1, g, 0},  {1, g, 0},  {-1, -g, 0}, {1, -g, 0}, {0, -1, g},  {0, 1, g},
                                             {0, -1, -g}, {0, 1, -g}, {g, 0, -1},  {g, 0, 1},  {-g, 0, -1}, {-g, 0, 1}};
  std::vector<uint32_t> tris = {0, 11, 5,  0, 5,  1, 0, 1, 7, 0, 7,  10, 0, 10, 11, 1, 5, 9, 5, 11,
                                4, 11, 10, 2, 10, 7, 6, 7, 1, 8, 3,  9,  4, 3,  4,  2, 3, 2, 6, 3,
                                6, 8,  3,  8, 9,  4, 9, 5, 2, 4, 11, 6,  2, 10, 8,  6, 7, 9, 8, 1};
  auto normalize = [](std::array<double, 3> d) {
    double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    return std::array<double, 3>{d[0] / len, d[1] / len, d[2] / len};
  };
  for (auto& d : dirs) d = normalize(d);
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> midpoint;
    auto mid = [&](uint32_t a, uint32_t b) {
      auto key = std::minmax(a, b);
      auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      dirs.push_back(normalize({dirs[a][0] + dirs[b][0], dirs[a][1] + dirs[b][1], dirs[a][2] + dirs[b][2]}));
      uint32_t id = uint32_t(dirs.size() - 1);
      midpoint[key] = id;
      return id;
    };
    std::vector<uint32_t> next;
    for (size_t t = 0; t < tris.size(); t += 3) {
      uint32_t a = tris[t], b = tris[t + 1], c = tris[t + 2];
      uint32_t ab = mid(a, b), bc = mid(b, c), ca = mid(c, a);
      next.insert(next.end(), {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca});
    }
    tris = std::move(next);
  }
  // Smooth bumps: a sum of Gaussian blobs at random directions.
  Rng rng(seed, "bumpy_sphere");
  struct Blob {
    std::array<double, 3> dir;
    double amplitude, width;
  };
  std::vector<Blob> blobs(24);
  for (Blob& b : blobs) {
    b.dir = normalize({rng.normal(), rng.normal(), rng.normal()});
    b.amplitude = rng.uniform(-1.0, 1.0);
    b.width = rng.uniform(0.15, 0.5);
  }
  Mesh mesh;
  mesh.name = fmt::format("bumpy sphere ({} subdivisions, seed {})", subdivisions, seed);
  for (const auto& d : dirs) {
    double h = 0;
    for (const Blob& b : blobs) {
      double dx = d[0] - b.dir[0], dy = d[1] - b.dir[1], dz = d[2] - b.dir[2];
      h += b.amplitude * std::exp(-(dx * dx + dy * dy + dz * dz) / (2 * b.width * b.width));
    }
    double r = radius * (1.0 + bump * std::tanh(h));
    mesh.positions.insert(mesh.positions.end(), {float(r * d[0]), float(r * d[1]), float(r * d[2])});
    mesh.colors.insert(mesh.colors.end(),
                       {float(0.5 + 0.45 * d[0]), float(0.5 + 0.45 * d[1]), float(0.5 + 0.45 * std::tanh(2 * h))});
  }
  mesh.indices = std::move(tris);
  compute_vertex_normals(mesh);
  mesh.validate();
  return mesh;
}

Mesh make_box(double size_x, double size_y, double size_z) {
  Mesh mesh;
  mesh.name = fmt::format("box {}x{}x{}", size_x, size_y, size_z);
  const double h[3] = {size_x / 2, size_y / 2, size_z / 2};
  // Each face: its axis, its sign, and a colour; four vertices of its own so normals are per face.
  for (int axis = 0; axis < 3; ++axis)
    for (int sign = -1; sign <= 1; sign += 2) {
      int u = (axis + 1) % 3, v = (axis + 2) % 3;
      uint32_t base = uint32_t(mesh.vertex_count());
      const double corners[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
      for (const auto& c : corners) {
        double p[3];
        p[axis] = sign * h[axis];
        p[u] = c[0] * h[u];
        p[v] = c[1] * h[v];
        mesh.positions.insert(mesh.positions.end(), {float(p[0]), float(p[1]), float(p[2])});
        float n[3] = {0, 0, 0};
        n[axis] = float(sign);
        mesh.normals.insert(mesh.normals.end(), {n[0], n[1], n[2]});
        float col[3] = {0.25f, 0.25f, 0.25f};
        col[axis] = sign > 0 ? 0.9f : 0.6f;
        mesh.colors.insert(mesh.colors.end(), {col[0], col[1], col[2]});
      }
      // (u, v, axis) is right-handed, so corners in (u, v) order are counter-clockwise seen from +axis.
      if (sign > 0)
        mesh.indices.insert(mesh.indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
      else
        mesh.indices.insert(mesh.indices.end(), {base, base + 2, base + 1, base, base + 3, base + 2});
    }
  mesh.validate();
  return mesh;
}

}  // namespace vkp
