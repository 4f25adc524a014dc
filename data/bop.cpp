#include "data/bop.h"

#include <cmath>
#include <filesystem>

#include "data/json_doc.h"
#include "data/ply.h"
#include "data/rotation_check.h"
#include "runtime/error.h"

namespace vkp::bop {

namespace fs = std::filesystem;
using data::finite_json;
using data::JsonDoc;
using json = nlohmann::json;

namespace {

constexpr double kMetresPerMm = 1e-3;

Eigen::Matrix3d matrix3(const std::vector<double>& v) {
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = v[size_t(r * 3 + c)];
  return m;
}

Eigen::Vector3d vector3(const std::vector<double>& v, double scale = 1.0) {
  return Eigen::Vector3d(v[0], v[1], v[2]) * scale;
}

json row_major(const Eigen::MatrixXd& m, const std::string& what, double scale = 1.0) {
  json a = json::array();
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) a.push_back(finite_json(m(r, c) * scale, what));
  return a;
}

json array4(const std::array<int, 4>& b) { return json::array({b[0], b[1], b[2], b[3]}); }

std::array<int, 4> box(const JsonDoc& doc, const json& object, const std::string& pointer, const std::string& key) {
  const std::vector<double> v = doc.numbers(object, pointer, key, 4);
  // Pixels, -1 for "none" (BOP's empty box): anything beyond an int is a broken file, not a box.
  for (double x : v)
    if (!(std::abs(x) <= 1e9))
      doc.fail(pointer + "/" + key, fmt::format("\"{}\" holds {}, not a box in pixels", key, x));
  return {int(v[0]), int(v[1]), int(v[2]), int(v[3])};
}

}  // namespace

ModelsInfo read_models_info(const std::string& path) {
  const JsonDoc doc = JsonDoc::read(path);
  ModelsInfo models;
  for (const auto& [key, entry] : doc.object_at(doc.root(), "").items()) {
    const std::string at = "/" + key;
    ModelInfo m;
    m.diameter_m = doc.number(entry, at, "diameter") * kMetresPerMm;
    for (int a = 0; a < 3; ++a) {
      const std::string axis(1, "xyz"[a]);
      m.min_m[a] = doc.number(entry, at, "min_" + axis) * kMetresPerMm;
      m.size_m[a] = doc.number(entry, at, "size_" + axis) * kMetresPerMm;
    }
    // An object of more than a kilometre is a unit mix-up or a broken file, and would overflow the metrics' sums.
    if (!(m.diameter_m > 0) || m.diameter_m > 1e3)
      doc.fail(at + "/diameter", fmt::format("diameter {} mm is outside (0, 1e6] mm", m.diameter_m / kMetresPerMm));
    if (const json* d = doc.optional_member(entry, at, "symmetries_discrete")) {
      const std::string sat = at + "/symmetries_discrete";
      for (size_t i = 0; i < doc.array_at(*d, sat).size(); ++i) {
        Eigen::Matrix4d T;
        const std::vector<double> v = doc.numbers_of((*d)[i], sat, 16);
        for (int r = 0; r < 4; ++r)
          for (int c = 0; c < 4; ++c) T(r, c) = v[size_t(r * 4 + c)];
        T.block<3, 1>(0, 3) *= kMetresPerMm;
        m.symmetries_discrete.push_back(T);
      }
    }
    if (const json* s = doc.optional_member(entry, at, "symmetries_continuous")) {
      const std::string sat = at + "/symmetries_continuous";
      for (size_t i = 0; i < doc.array_at(*s, sat).size(); ++i) {
        ContinuousSymmetry c;
        c.axis = vector3(doc.numbers((*s)[i], sat + "/" + std::to_string(i), "axis", 3));
        c.offset_m = vector3(doc.numbers((*s)[i], sat + "/" + std::to_string(i), "offset", 3), kMetresPerMm);
        if (c.axis.norm() == 0) doc.fail(sat, "continuous symmetry axis is zero");
        m.symmetries_continuous.push_back(c);
      }
    }
    models[doc.id_key(key, "an object id")] = m;
  }
  return models;
}

void write_models_info(const std::string& path, const ModelsInfo& models) {
  std::vector<std::pair<std::string, json>> entries;
  for (const auto& [obj_id, m] : models) {
    const std::string what = fmt::format("{} object {}", path, obj_id);
    json e = {{"diameter", finite_json(m.diameter_m / kMetresPerMm, what)}};
    for (int a = 0; a < 3; ++a) {
      const std::string axis(1, "xyz"[a]);
      e["min_" + axis] = finite_json(m.min_m[a] / kMetresPerMm, what);
      e["size_" + axis] = finite_json(m.size_m[a] / kMetresPerMm, what);
    }
    if (!m.symmetries_discrete.empty()) {
      json d = json::array();
      for (Eigen::Matrix4d T : m.symmetries_discrete) {
        T.block<3, 1>(0, 3) /= kMetresPerMm;
        d.push_back(row_major(T, what));
      }
      e["symmetries_discrete"] = d;
    }
    if (!m.symmetries_continuous.empty()) {
      json s = json::array();
      for (const auto& c : m.symmetries_continuous)
        s.push_back({{"axis", row_major(c.axis.transpose(), what)},
                     {"offset", row_major(c.offset_m.transpose(), what, 1.0 / kMetresPerMm)}});
      e["symmetries_continuous"] = s;
    }
    entries.emplace_back(std::to_string(obj_id), e);
  }
  data::write_json_lines(path, entries);
}

namespace {

SceneGt parse_scene_gt(const JsonDoc& doc) {
  SceneGt scene;
  data::RotationChecker rotations(doc.path());
  for (const auto& [key, instances] : doc.object_at(doc.root(), "").items()) {
    const std::string at = "/" + key;
    std::vector<GtInstance>& list = scene[doc.id_key(key, "an image id")];
    for (size_t i = 0; i < doc.array_at(instances, at).size(); ++i) {
      const std::string iat = at + "/" + std::to_string(i);
      GtInstance g;
      g.R_m2c = rotations.check(matrix3(doc.numbers(instances[i], iat, "cam_R_m2c", 9)),
                                fmt::format("line {}, {}/cam_R_m2c", doc.line(iat), iat));
      g.t_m2c_m = vector3(doc.numbers(instances[i], iat, "cam_t_m2c", 3), kMetresPerMm);
      g.obj_id = doc.natural(instances[i], iat, "obj_id");
      list.push_back(g);
    }
  }
  return scene;
}

}  // namespace

SceneGt read_scene_gt(const std::string& path) { return parse_scene_gt(JsonDoc::read(path)); }

void write_scene_gt(const std::string& path, const SceneGt& scene) {
  std::vector<std::pair<std::string, json>> entries;
  for (const auto& [im_id, instances] : scene) {
    const std::string what = fmt::format("{} image {}", path, im_id);
    json list = json::array();
    for (const GtInstance& g : instances)
      list.push_back({{"cam_R_m2c", row_major(g.R_m2c, what)},
                      {"cam_t_m2c", row_major(g.t_m2c_m.transpose(), what, 1.0 / kMetresPerMm)},
                      {"obj_id", g.obj_id}});
    entries.emplace_back(std::to_string(im_id), list);
  }
  data::write_json_lines(path, entries);
}

SceneCamera read_scene_camera(const std::string& path) {
  const JsonDoc doc = JsonDoc::read(path);
  SceneCamera cameras;
  data::RotationChecker rotations(path);
  for (const auto& [key, entry] : doc.object_at(doc.root(), "").items()) {
    const std::string at = "/" + key;
    CameraInfo c;
    c.K = matrix3(doc.numbers(entry, at, "cam_K", 9));
    if (!(c.K(0, 0) > 0) || !(c.K(1, 1) > 0) || c.K(1, 0) != 0 || c.K(2, 0) != 0 || c.K(2, 1) != 0 || c.K(2, 2) != 1)
      doc.fail(at + "/cam_K", "not a camera matrix [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
    // depth_scale is absent from some datasets' RGB-only splits; BOP's default is 1.
    if (doc.optional_member(entry, at, "depth_scale")) c.depth_scale = doc.number(entry, at, "depth_scale");
    if (c.depth_scale <= 0) doc.fail(at + "/depth_scale", "depth_scale must be positive");
    const bool has_R = doc.optional_member(entry, at, "cam_R_w2c"), has_t = doc.optional_member(entry, at, "cam_t_w2c");
    if (has_R != has_t) doc.fail(at, fmt::format("missing key \"{}\"", has_R ? "cam_t_w2c" : "cam_R_w2c"));
    if (has_R) {
      c.R_w2c = rotations.check(matrix3(doc.numbers(entry, at, "cam_R_w2c", 9)),
                                fmt::format("line {}, {}/cam_R_w2c", doc.line(at), at));
      c.t_w2c_m = vector3(doc.numbers(entry, at, "cam_t_w2c", 3), kMetresPerMm);
    }
    cameras[doc.id_key(key, "an image id")] = c;
  }
  return cameras;
}

void write_scene_camera(const std::string& path, const SceneCamera& cameras) {
  std::vector<std::pair<std::string, json>> entries;
  for (const auto& [im_id, c] : cameras) {
    const std::string what = fmt::format("{} image {}", path, im_id);
    json e = {{"cam_K", row_major(c.K, what)}, {"depth_scale", finite_json(c.depth_scale, what)}};
    if (c.R_w2c && c.t_w2c_m) {
      e["cam_R_w2c"] = row_major(*c.R_w2c, what);
      e["cam_t_w2c"] = row_major(c.t_w2c_m->transpose(), what, 1.0 / kMetresPerMm);
    }
    entries.emplace_back(std::to_string(im_id), e);
  }
  data::write_json_lines(path, entries);
}

namespace {

SceneGtInfo parse_scene_gt_info(const JsonDoc& doc) {
  SceneGtInfo scene;
  for (const auto& [key, instances] : doc.object_at(doc.root(), "").items()) {
    const std::string at = "/" + key;
    std::vector<GtInfo>& list = scene[doc.id_key(key, "an image id")];
    for (size_t i = 0; i < doc.array_at(instances, at).size(); ++i) {
      const std::string iat = at + "/" + std::to_string(i);
      const json& e = instances[i];
      GtInfo g;
      g.bbox_obj = box(doc, e, iat, "bbox_obj");
      g.bbox_visib = box(doc, e, iat, "bbox_visib");
      g.px_count_visib = doc.natural(e, iat, "px_count_visib");
      g.visib_fract = doc.number(e, iat, "visib_fract");
      if (doc.optional_member(e, iat, "px_count_all")) g.px_count_all = doc.natural(e, iat, "px_count_all");
      if (doc.optional_member(e, iat, "px_count_valid")) g.px_count_valid = doc.natural(e, iat, "px_count_valid");
      list.push_back(g);
    }
  }
  return scene;
}

}  // namespace

SceneGtInfo read_scene_gt_info(const std::string& path) { return parse_scene_gt_info(JsonDoc::read(path)); }

void write_scene_gt_info(const std::string& path, const SceneGtInfo& scene) {
  std::vector<std::pair<std::string, json>> entries;
  for (const auto& [im_id, instances] : scene) {
    json list = json::array();
    for (const GtInfo& g : instances) {
      json e = {{"bbox_obj", array4(g.bbox_obj)}, {"bbox_visib", array4(g.bbox_visib)}};
      if (g.px_count_all >= 0) e["px_count_all"] = g.px_count_all;
      if (g.px_count_valid >= 0) e["px_count_valid"] = g.px_count_valid;
      e["px_count_visib"] = g.px_count_visib;
      e["visib_fract"] = finite_json(g.visib_fract, fmt::format("{} image {}", path, im_id));
      list.push_back(e);
    }
    entries.emplace_back(std::to_string(im_id), list);
  }
  data::write_json_lines(path, entries);
}

Scene read_scene(const std::string& dir) {
  Scene s;
  s.dir = dir;
  const std::string camera_path = (fs::path(dir) / "scene_camera.json").string();
  const std::string gt_path = (fs::path(dir) / "scene_gt.json").string();
  const std::string info_path = (fs::path(dir) / "scene_gt_info.json").string();
  s.camera = read_scene_camera(camera_path);
  if (!fs::exists(gt_path)) {
    if (fs::exists(info_path)) vkp::fail("{}: no {} beside it", info_path, gt_path);
    return s;
  }
  const JsonDoc gt_doc = JsonDoc::read(gt_path);
  s.gt = parse_scene_gt(gt_doc);
  for (const auto& [im_id, instances] : s.gt)
    if (!s.camera.count(im_id))
      gt_doc.fail("/" + std::to_string(im_id), fmt::format("image {} has no entry in {}", im_id, camera_path));
  if (!fs::exists(info_path)) return s;
  const JsonDoc info_doc = JsonDoc::read(info_path);
  s.gt_info = parse_scene_gt_info(info_doc);
  for (const auto& [im_id, instances] : s.gt) {
    const auto it = s.gt_info.find(im_id);
    if (it == s.gt_info.end())
      gt_doc.fail("/" + std::to_string(im_id), fmt::format("image {} has no entry in {}", im_id, info_path));
    if (it->second.size() != instances.size())
      info_doc.fail("/" + std::to_string(im_id), fmt::format("image {} has {} instances, {} has {}", im_id,
                                                             it->second.size(), gt_path, instances.size()));
  }
  for (const auto& [im_id, infos] : s.gt_info)
    if (!s.gt.count(im_id))
      info_doc.fail("/" + std::to_string(im_id), fmt::format("image {} has no entry in {}", im_id, gt_path));
  return s;
}

void write_scene(const std::string& dir, const Scene& s) {
  fs::create_directories(dir);
  write_scene_camera((fs::path(dir) / "scene_camera.json").string(), s.camera);
  write_scene_gt((fs::path(dir) / "scene_gt.json").string(), s.gt);
  if (!s.gt_info.empty()) write_scene_gt_info((fs::path(dir) / "scene_gt_info.json").string(), s.gt_info);
}

std::string scene_dir(const std::string& root, const std::string& split, int scene_id) {
  return (fs::path(root) / split / fmt::format("{:06d}", scene_id)).string();
}

std::string model_path(const std::string& root, int obj_id) {
  return (fs::path(root) / "models" / fmt::format("obj_{:06d}.ply", obj_id)).string();
}

std::string models_info_path(const std::string& root) {
  return (fs::path(root) / "models" / "models_info.json").string();
}

std::vector<Eigen::Vector3d> read_model_points_m(const std::string& root, int obj_id) {
  std::vector<Eigen::Vector3d> points = data::read_ply_vertices(model_path(root, obj_id));
  if (points.empty()) vkp::fail("{}: the model has no vertices", model_path(root, obj_id));
  for (Eigen::Vector3d& p : points) p *= kMetresPerMm;
  return points;
}

std::string rgb_path(const std::string& dir, int im_id) {
  const fs::path png = fs::path(dir) / "rgb" / fmt::format("{:06d}.png", im_id);
  const fs::path jpg = fs::path(dir) / "rgb" / fmt::format("{:06d}.jpg", im_id);
  return (!fs::exists(png) && fs::exists(jpg) ? jpg : png).string();
}

std::string depth_path(const std::string& dir, int im_id) {
  return (fs::path(dir) / "depth" / fmt::format("{:06d}.png", im_id)).string();
}

std::string mask_path(const std::string& dir, int im_id, int gt_index) {
  return (fs::path(dir) / "mask" / fmt::format("{:06d}_{:06d}.png", im_id, gt_index)).string();
}

std::string mask_visib_path(const std::string& dir, int im_id, int gt_index) {
  return (fs::path(dir) / "mask_visib" / fmt::format("{:06d}_{:06d}.png", im_id, gt_index)).string();
}

}  // namespace vkp::bop
