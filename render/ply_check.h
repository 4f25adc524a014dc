#pragma once
// A strict PLY checker that load_mesh (render/mesh.h) runs before assimp sees a PLY file. assimp 5.2's PLY reader
// trusts the header: a short or cut file, a face count byte that lies, an index past the vertices or a blank line
// in an ascii body make it read past its buffers, assert, loop forever or return a silently different mesh. So
// every byte is checked here first, and assimp only parses files this checker accepts.
//
// Accepted: "ply", then "format ascii|binary_little_endian|binary_big_endian 1.0" on the second line, then
// element, property (scalar or "list <count type> <item type>"), comment and obj_info lines up to end_header,
// all within kMaxPlyHeaderBytes, with no blank line and no comment among an element's properties. An element
// "vertex" with scalar x, y and z; an optional element "face" after it, with one integer list vertex_indices (or
// vertex_index) of 3 to kMaxFaceCorners indices, each in [0, vertex count), and an optional texcoord list of two
// values per corner. Other elements are checked for their layout only, and those assimp does not know by name
// (all but edge and material) must follow the vertices and faces. Floating-point values must be finite. An ascii
// body holds exactly one line per entry (blank lines only at the end); a binary body has exactly the bytes its
// header's counts need.
#include <cstddef>
#include <string>
#include <string_view>

namespace vkp {

inline constexpr size_t kMaxPlyHeaderBytes = 64 * 1024;
inline constexpr size_t kMaxFaceCorners = 64;

// What a checked file promises, to compare with what assimp makes of it.
struct PlySummary {
  bool binary = false;
  size_t vertex_count = 0;
  size_t face_count = 0;
  size_t triangle_count = 0;  // the sum of (corners - 2) over the faces: the count after triangulation
  size_t body_offset = 0;     // the first byte after the end_header line
};

// Whether assimp's PLY reader would take `head` (the file's first bytes): it looks at the first three only, in
// any case.
bool looks_like_ply(std::string_view head);

// Checks the whole file `bytes`; the first problem is an Error "mesh '<name>': ..." that says what is wrong and
// where (header line, body line, entry or byte).
PlySummary check_ply(const std::string& name, std::string_view bytes);

}  // namespace vkp
