#pragma once
// The project's own object set for synthetic BOP data: procedural meshes in millimetres at LINEMOD-like sizes
// (60-200 mm diameter), with vertex normals and colours, each with its models_info.json entry. The model origin is
// the bounding-box centre (BOP). Symmetries are declared as BOP writes them and include the colours: an object is
// symmetric only where shape and colour both map onto themselves.
#include <cstdint>
#include <string>
#include <vector>

#include "data/bop.h"
#include "render/mesh.h"

namespace vkp::synth {

struct SynthObject {
  int obj_id = 0;       // 1-based, as in BOP
  std::string name;     // "bumpy_sphere", "box", ...
  Mesh mesh;            // millimetres
  bop::ModelInfo info;  // metres (the BOP writer converts)
};

// The object kinds, in obj_id order: bumpy_sphere, box, cylinder, torus, cone, drill, checker_block.
const std::vector<std::string>& object_names();
// Object `obj_id` (1..object_names().size()); the seed varies the bumpy sphere's bumps, the colours, the surface
// pattern and the sizes (within +-10%), never the symmetries. `surface_pattern` (the default)
// shades the colours with a smooth random brightness pattern over the surface that keeps the declared symmetries,
// and subdivides the box-shaped parts to carry it; false gives plain-coloured objects.
SynthObject make_object(int obj_id, uint64_t seed, bool surface_pattern = true);
// Objects `obj_ids` in that order, or all of them when it is empty.
std::vector<SynthObject> make_objects(uint64_t seed, bool surface_pattern = true, const std::vector<int>& obj_ids = {});

// models_info entry of a mesh in mm: diameter = largest distance between two vertices (exact, O(N^2) over the
// distinct vertices), min / size from the vertices; symmetries as given (mm).
bop::ModelInfo model_info(const Mesh& mesh_mm, std::vector<Eigen::Matrix4d> symmetries_discrete_mm = {},
                          std::vector<bop::ContinuousSymmetry> symmetries_continuous = {});

// Writes models/obj_XXXXXX.ply (binary, BOP layout) and models/models_info.json under `dataset_root`.
void write_models(const std::string& dataset_root, const std::vector<SynthObject>& objects);

}  // namespace vkp::synth
