#pragma once
// Triangle meshes for the renderer: loaded with assimp (PLY with vertex colours and normals as in BOP, OBJ with a
// texture image), generated (bumpy spheres, boxes) and written back (PLY, OBJ) for datasets and tests.
// Units are the file's: BOP models are in millimetres, and so is everything the renderer computes.
#include <cstdint>
#include <string>
#include <vector>

namespace vkp {

// RGBA8 texels, row 0 at the top of the image (as stored in image files).
struct Texture {
  int width = 0;
  int height = 0;
  std::vector<uint32_t> rgba;  // r | g << 8 | b << 16 | a << 24
  bool empty() const { return rgba.empty(); }
};

struct Mesh {
  std::string name;               // the file or generator, for messages
  std::vector<float> positions;   // x y z per vertex, model frame
  std::vector<float> normals;     // x y z per vertex, or empty (the renderer then uses face normals)
  std::vector<float> colors;      // r g b in [0, 1] per vertex, or empty
  std::vector<float> uvs;         // u v per vertex (OpenGL convention: v = 0 at the image bottom), or empty
  std::vector<uint32_t> indices;  // three per triangle, counter-clockwise seen from outside
  Texture texture;                // used when uvs are given

  size_t vertex_count() const { return positions.size() / 3; }
  size_t triangle_count() const { return indices.size() / 3; }
  // Throws an Error naming the mesh when array sizes disagree or an index is out of range.
  void validate() const;
  // Half the largest distance between two bounding-box corners, and the box centre.
  double bounding_radius() const;
  void bounding_center(double center[3]) const;
};

// Reads a mesh with assimp (PLY ascii or binary, OBJ + MTL + texture, and whatever else assimp reads). All meshes
// of the file are merged. Fails with an Error naming the file when it is missing, empty, has no triangles, or its
// texture cannot be read. A PLY file (by its name or its first bytes) is checked in full before assimp reads it
// (render/ply_check.h), and every import is checked after: vertex values finite, face indices in range, and for a
// PLY the triangle count its faces promise. A malformed file is an Error saying what is wrong, never a crash.
Mesh load_mesh(const std::string& path);

// Writes a PLY in BOP's layout (x y z nx ny nz red green blue [texture_u texture_v], vertex_indices).
void save_ply(const Mesh& mesh, const std::string& path, bool binary = true);
// Writes path (.obj), its .mtl and, when the mesh has a texture, <stem>_texture.png beside it.
void save_obj(const Mesh& mesh, const std::string& path);

// An icosphere subdivided `subdivisions` times (20 * 4^s triangles; 5 gives 20,480) with smooth random bumps of
// amplitude `bump` (relative to the radius), vertex normals and colours.
Mesh make_bumpy_sphere(int subdivisions, double radius, double bump, uint64_t seed);
// An axis-aligned box centred at the origin, 12 triangles, one colour per face, face normals.
Mesh make_box(double size_x, double size_y, double size_z);

}  // namespace vkp
