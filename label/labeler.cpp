// The labeling pipeline (labeler.h): front end (features, odometry, loop closures), then the three back-end stages
// and the BOP output.
#include "label/labeler.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <numeric>

#include "label/label_eval.h"
#include "label/label_output.h"
#include "runtime/clock.h"
#include "runtime/error.h"

namespace vkp::label {

namespace {

using Clock = std::chrono::steady_clock;

// ICP results above these are not trusted as odometry or loop closures: the depth noise of a correct alignment
// stays well below them, a wrong one (too little overlap, a local minimum) does not.
constexpr double kMaxIcpRmsM = 0.005;
constexpr double kMinIcpOverlap = 0.3;
// A loop closure's feature fit and its ICP refinement must agree this well: ICP from a wrong start converges to a
// wrong but self-consistent alignment.
constexpr double kLoopAgreementM = 0.02, kLoopAgreementDeg = 3;
// Feature matches kept for the bundle adjustment must also agree with the final (ICP) relative pose.
constexpr double kTrackInlierM = 0.01;
constexpr size_t kMinTrackLength = 3;

struct FrameData {
  FrameFeatures features;
  data::ImageF32 depth_m;
};

struct MatchSet {
  int frame_a = 0, frame_b = 0;  // frame indices; the matches' a / b refer to them
  std::vector<Match> matches;
};

struct ChainBreak {
  int frame = -1;  // index of the first frame that could not be linked
  std::string reason;
};

// The 3-D points behind the feature fit's inliers (source = frame b, target = frame a).
FeatureAnchors anchors_of(const FrameMatch& fm, const FrameFeatures& a, const FrameFeatures& b) {
  FeatureAnchors anchors;
  if (!fm.fit.ok) return anchors;
  for (const Match& m : fm.inliers) {
    anchors.source_m.push_back(b.features[size_t(m.b)].point_m);
    anchors.target_m.push_back(a.features[size_t(m.a)].point_m);
  }
  return anchors;
}

// The matches of `fm` whose 3-D points agree with a_from_b (the ICP result).
std::vector<Match> consistent_matches(const FrameMatch& fm, const FrameFeatures& a, const FrameFeatures& b,
                                      const Eigen::Isometry3d& a_from_b) {
  std::vector<Match> kept;
  for (const Match& m : fm.inliers)
    if ((a_from_b * b.features[size_t(m.b)].point_m - a.features[size_t(m.a)].point_m).norm() < kTrackInlierM)
      kept.push_back(m);
  return kept;
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[size_t(x)] != x) x = parent[size_t(x)] = parent[size_t(parent[size_t(x)])];
    return x;
  }
  void unite(int a, int b) { parent[size_t(find(a))] = find(b); }
};

// Feature tracks through the matches (marker corners join by id through their matches too); a track that sees
// two features in one frame is ambiguous and dropped.
BundleProblem build_bundle_problem(const std::vector<FrameFeatures>& features, const std::vector<MatchSet>& sets,
                                   const std::vector<Eigen::Isometry3d>& world_from_frame, const Intrinsics& k) {
  std::vector<int> offset(features.size() + 1, 0);
  for (size_t f = 0; f < features.size(); ++f) offset[f + 1] = offset[f] + int(features[f].features.size());
  UnionFind tracks(size_t(offset.back()));
  for (const MatchSet& s : sets)
    for (const Match& m : s.matches) tracks.unite(offset[size_t(s.frame_a)] + m.a, offset[size_t(s.frame_b)] + m.b);
  std::map<int, std::vector<std::pair<int, int>>> members;  // root -> (frame, feature)
  for (size_t f = 0; f < features.size(); ++f)
    for (size_t i = 0; i < features[f].features.size(); ++i) {
      members[tracks.find(offset[f] + int(i))].push_back({int(f), int(i)});
    }
  BundleProblem problem;
  problem.k = k;
  problem.world_from_frame = world_from_frame;
  for (const auto& [root, seen] : members) {
    if (seen.size() < kMinTrackLength) continue;
    bool repeated = false;
    for (size_t i = 1; i < seen.size(); ++i) repeated |= seen[i].first == seen[i - 1].first;
    if (repeated) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    const int point = int(problem.points_world_m.size());
    for (const auto& [frame, feature] : seen) {
      const Feature& f = features[size_t(frame)].features[size_t(feature)];
      mean += world_from_frame[size_t(frame)] * f.point_m;
      problem.observations.push_back({frame, point, f.pixel, f.point_m.z(), f.marker_corner >= 0, f.size_px});
    }
    problem.points_world_m.push_back(mean / double(seen.size()));
  }
  return problem;
}

// The edge from -> to that ICP measured (odometry or loop closure), with ICP's information when asked for.
PoseEdge icp_edge(int from, int to, const IcpResult& icp, bool icp_information) {
  PoseEdge edge{from, to, icp.target_from_source};
  if (icp_information)
    edge.information = edge_information_from_icp(icp.information, icp.target_from_source, edge.sigma_m, edge.sigma_deg);
  return edge;
}

Intrinsics intrinsics_of(const bop::CameraInfo& camera) {
  return {camera.K(0, 0), camera.K(1, 1), camera.K(0, 2), camera.K(1, 2)};
}

// Loop closures of frame i (index) against the keyframes the current odometry puts nearby: each verified by
// feature RANSAC, ICP from there and their agreement becomes a pose-graph edge and a match set.
void close_loops(int i, const FrameData& frame, const std::map<int, FrameData>& keyframes,
                 const std::vector<Eigen::Isometry3d>& odometry, const Intrinsics& k, const LabelOptions& o,
                 LabelReport& report, std::vector<MatchSet>& match_sets) {
  std::vector<std::pair<double, int>> nearby;
  for (const auto& [j, key] : keyframes) {
    if (i - j < o.loop_min_gap) continue;
    const Eigen::Isometry3d relative = odometry[size_t(j)].inverse() * odometry.back();
    if (relative.translation().norm() > o.loop_max_distance_m || rotation_angle_deg(relative) > o.loop_max_angle_deg)
      continue;
    nearby.push_back({relative.translation().norm() + 0.01 * rotation_angle_deg(relative), j});
  }
  std::sort(nearby.begin(), nearby.end());
  for (size_t c = 0; c < nearby.size() && int(c) < o.max_loops_per_check; ++c) {
    const int j = nearby[c].second;
    const FrameData& key = keyframes.at(j);
    const FrameMatch loop = match_frames(key.features, frame.features, o.ransac);
    if (!loop.fit.ok || int(loop.fit.inliers.size()) < o.min_loop_inliers) continue;
    const IcpResult refined = icp_point_to_plane(frame.depth_m, key.depth_m, k, loop.fit.dst_from_src, o.icp,
                                                 anchors_of(loop, key.features, frame.features));
    const Eigen::Isometry3d change = loop.fit.dst_from_src.inverse() * refined.target_from_source;
    if (!refined.ok || refined.rms_m > kMaxIcpRmsM || refined.overlap < kMinIcpOverlap ||
        change.translation().norm() > kLoopAgreementM || rotation_angle_deg(change) > kLoopAgreementDeg)
      continue;
    PoseEdge edge = icp_edge(j, i, refined, o.icp_edge_information);
    edge.loop_closure = true;
    report.edges.push_back(edge);
    match_sets.push_back({j, i, consistent_matches(loop, key.features, frame.features, refined.target_from_source)});
    ++report.loop_closures;
  }
}

// The back end's stages on the linked frames: the odometry, the pose graph over the odometry and loop edges, then
// bundle adjustment of the poses and the feature points with the edges as priors.
void run_back_end(LabelReport& report, const std::vector<Eigen::Isometry3d>& odometry,
                  const std::vector<FrameFeatures>& features, const std::vector<MatchSet>& match_sets,
                  const Intrinsics& k, const LabelOptions& o) {
  auto stage_start = Clock::now();
  report.stages.push_back({"odometry", odometry, 0});
  std::vector<Eigen::Isometry3d> graph = odometry;
  optimize_pose_graph(graph, report.edges);
  report.stages.push_back({"+ pose graph", graph, seconds_since(stage_start)});
  stage_start = Clock::now();
  BundleProblem bundle = build_bundle_problem(features, match_sets, graph, k);
  bundle.pose_priors = report.edges;
  report.bundle = bundle_adjust(bundle, o.bundle);
  report.stages.push_back({"+ bundle adjustment", bundle.world_from_frame, seconds_since(stage_start)});
}

}  // namespace

bop::SceneGt propagate_labels(const std::vector<bop::GtInstance>& first, const std::vector<int>& im_ids,
                              const std::vector<Eigen::Isometry3d>& world_from_frame) {
  bop::SceneGt labels;
  for (size_t i = 0; i < im_ids.size() && i < world_from_frame.size(); ++i) {
    const Eigen::Isometry3d camera_from_world = world_from_frame[i].inverse();
    for (const bop::GtInstance& g : first) {
      Eigen::Isometry3d world_from_model = Eigen::Isometry3d::Identity();
      world_from_model.linear() = g.R_m2c;
      world_from_model.translation() = g.t_m2c_m;
      const Eigen::Isometry3d m2c = camera_from_world * world_from_model;
      labels[im_ids[i]].push_back({g.obj_id, m2c.linear(), m2c.translation()});
    }
  }
  return labels;
}

LabelReport label_sequence(const LabelOptions& o, std::shared_ptr<Device> device) {
  const auto start = Clock::now();
  auto say = [&](const std::string& line) {
    if (o.progress) o.progress(line);
  };
  namespace fs = std::filesystem;
  const std::string camera_path = (fs::path(o.scene_dir) / "scene_camera.json").string();
  const bop::SceneCamera cameras = bop::read_scene_camera(camera_path);
  if (cameras.size() < 2) fail("{}: a sequence needs at least 2 frames, found {}", camera_path, cameras.size());
  LabelReport report;
  for (const auto& [im_id, camera] : cameras) report.im_ids.push_back(im_id);
  const bop::SceneGt first_file = bop::read_scene_gt(o.first_frame_path);
  const auto first_it = first_file.find(report.im_ids[0]);
  if (first_it == first_file.end() || first_it->second.empty())
    fail("{}: no objects for the sequence's first frame {}", o.first_frame_path, report.im_ids[0]);
  const std::vector<bop::GtInstance> first = first_it->second;
  const std::string models_dir = o.models_dir.empty()
                                     ? (fs::path(o.scene_dir) / ".." / ".." / "models").lexically_normal().string()
                                     : o.models_dir;
  const Intrinsics k = intrinsics_of(cameras.begin()->second);
  for (const auto& [im_id, camera] : cameras)
    if (!camera.K.isApprox(cameras.begin()->second.K))
      fail("{}: frame {} has other intrinsics than frame {} (one camera per sequence)", camera_path, im_id,
           report.im_ids[0]);

  // Front end.
  const size_t n = report.im_ids.size();
  std::vector<FrameFeatures> features;
  std::vector<MatchSet> match_sets;
  std::vector<Eigen::Isometry3d> odometry = {Eigen::Isometry3d::Identity()};
  std::map<int, FrameData> keyframes;  // frame index -> features (with descriptors) and depth
  FrameData previous;
  Eigen::Isometry3d last_motion = Eigen::Isometry3d::Identity();
  ChainBreak chain_break;
  LabelImageSize size;
  for (size_t i = 0; i < n; ++i) {
    const int im_id = report.im_ids[i];
    const bop::CameraInfo& camera = cameras.at(im_id);
    const std::string rgb_file = bop::rgb_path(o.scene_dir, im_id), depth_file = bop::depth_path(o.scene_dir, im_id);
    FrameData frame;
    const data::ImageU8 rgb = bop::read_rgb(rgb_file);
    frame.depth_m = bop::read_depth(depth_file, camera.depth_scale);
    if (rgb.width != frame.depth_m.width || rgb.height != frame.depth_m.height)
      fail("{}: {}x{} pixels, but {} has {}x{}", depth_file, frame.depth_m.width, frame.depth_m.height, rgb_file,
           rgb.width, rgb.height);
    size = {rgb.width, rgb.height};
    frame.features = extract_features(rgb, frame.depth_m, k, o.features);
    if (frame.features.marker_count == 0) report.few_marker_frames.push_back(im_id);

    if (i > 0) {
      // Odometry: previous <- this frame, features first, ICP from there (or alone from the last motion).
      const FrameMatch fm = match_frames(previous.features, frame.features, o.ransac);
      const bool icp_only = !fm.fit.ok;
      const IcpResult icp =
          icp_point_to_plane(frame.depth_m, previous.depth_m, k, icp_only ? last_motion : fm.fit.dst_from_src, o.icp,
                             anchors_of(fm, previous.features, frame.features));
      if (!icp.ok || icp.rms_m > kMaxIcpRmsM || icp.overlap < kMinIcpOverlap) {
        chain_break.frame = int(i);
        chain_break.reason =
            fmt::format("{} feature inliers of {} matches, ICP {} ({} correspondences, overlap {:.2f}, rms {:.1f} mm)",
                        fm.fit.inliers.size(), fm.candidates, icp.ok ? "unreliable" : "failed", icp.correspondences,
                        icp.overlap, icp.rms_m * 1e3);
        break;
      }
      if (icp_only) report.icp_only_frames.push_back(im_id);
      report.edges.push_back(icp_edge(int(i) - 1, int(i), icp, o.icp_edge_information));
      match_sets.push_back(
          {int(i) - 1, int(i), consistent_matches(fm, previous.features, frame.features, icp.target_from_source)});
      odometry.push_back(odometry.back() * icp.target_from_source);
      last_motion = icp.target_from_source;

      if (int(i) % o.loop_check_stride == 0) close_loops(int(i), frame, keyframes, odometry, k, o, report, match_sets);
    }
    if (int(i) % o.keyframe_stride == 0) keyframes[int(i)] = frame;
    features.push_back(frame.features);
    // Only keyframes need descriptors later: the others would hold ~0.5 MB each for nothing.
    if (int(i) % o.keyframe_stride != 0) features.back().descriptors = {};
    previous = std::move(frame);
    if ((i + 1) % 25 == 0 || i + 1 == n)
      say(fmt::format("label: frame {}/{} ({} loop closures, {} ICP-only frames)", i + 1, n, report.loop_closures,
                      report.icp_only_frames.size()));
  }
  const size_t linked = odometry.size();
  const std::vector<int> all_im_ids = report.im_ids;
  report.im_ids.resize(linked);
  report.seconds_front_end = seconds_since(start);

  run_back_end(report, odometry, features, match_sets, k, o);
  say(fmt::format("label: bundle adjustment of {} points, {} observations: rms {:.3f} -> {:.3f} px",
                  report.bundle.points, report.bundle.observations, report.bundle.rms_reprojection_before_px,
                  report.bundle.rms_reprojection_after_px));

  if (!o.gt_path.empty()) {
    const bop::SceneGt gt = bop::read_scene_gt(o.gt_path);
    std::vector<int> obj_ids;
    for (const bop::GtInstance& g : first) obj_ids.push_back(g.obj_id);
    const ModelPoints models = load_model_points(models_dir, obj_ids);
    for (const StagePoses& stage : report.stages)
      report.errors.push_back(score_stage(stage.name, report.im_ids, stage.world_from_frame,
                                          propagate_labels(first, report.im_ids, stage.world_from_frame), gt, models));
  }

  const auto output_start = Clock::now();
  const std::vector<Eigen::Isometry3d>& final_poses = report.stages.back().world_from_frame;
  bop::SceneCamera recovered;
  for (size_t i = 0; i < linked; ++i) {
    bop::CameraInfo camera = cameras.at(report.im_ids[i]);
    const Eigen::Isometry3d camera_from_world = final_poses[i].inverse();
    camera.R_w2c = camera_from_world.linear();
    camera.t_w2c_m = camera_from_world.translation();
    recovered[report.im_ids[i]] = camera;
  }
  write_labels(o.out_dir, propagate_labels(first, report.im_ids, final_poses), recovered, size, models_dir, o.masks,
               device, o.progress, o.scene_dir);
  report.seconds_output = seconds_since(output_start);
  report.seconds_total = seconds_since(start);
  if (chain_break.frame >= 0) {
    const int broken = all_im_ids[size_t(chain_break.frame)];
    fail("{}: the chain breaks at frame {} (after frame {}): {}; the labels of frames {}..{} are written to {}",
         o.scene_dir, broken, report.im_ids.back(), chain_break.reason, report.im_ids.front(), report.im_ids.back(),
         o.out_dir);
  }
  return report;
}

std::string format_stage_table(const std::vector<StageErrors>& errors) {
  std::string out = fmt::format("{:<22} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n", "stage", "traj mm",
                                "traj max", "traj deg", "traj max", "ADD mm", "ADD max", "label deg", "label max");
  for (const StageErrors& e : errors)
    out += fmt::format("{:<22} {:>10.3f} {:>10.3f} {:>10.4f} {:>10.4f} {:>10.3f} {:>10.3f} {:>10.4f} {:>10.4f}\n",
                       e.name, e.trajectory_mean_mm, e.trajectory_max_mm, e.trajectory_mean_deg, e.trajectory_max_deg,
                       e.label_add_mean_mm, e.label_add_max_mm, e.label_rotation_mean_deg, e.label_rotation_max_deg);
  return out;
}

}  // namespace vkp::label
