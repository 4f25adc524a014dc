#pragma once
// The vertex positions of a PLY file: every vertex of its "vertex" element, in file order, as stored (identical
// positions kept). This is the point set the BOP toolkit's inout.load_ply hands to ADD, ADD-S and Proj2D;
// render/mesh.h's assimp loader joins identical vertices, so its vertex list can be shorter and the metrics would
// average over other points.
//
// Reads ascii, binary_little_endian and binary_big_endian; x, y and z may have any scalar type (char .. double);
// other properties, list properties and other elements, before or after the vertices, are skipped. A malformed
// file is an Error naming it and what is wrong: the header line, the ascii line and token, or for binary data the
// element and the bytes its header counts need against the file size.
#include <Eigen/Core>
#include <string>
#include <vector>

namespace vkp::data {

std::vector<Eigen::Vector3d> read_ply_vertices(const std::string& path);  // in the file's units

}  // namespace vkp::data
