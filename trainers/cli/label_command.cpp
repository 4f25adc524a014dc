// `vkpose label SCENE_DIR --first-frame scene_gt_0.json --out DIR [--gt scene_gt.json]`: the automatic labeling of
// the STPose paper's section 3.4 (label/labeler.h). Prints the per-frame fallbacks, the loop closures and, with --gt,
// the error of each stage (odometry, + pose graph, + bundle adjustment) as a table.
#include <CLI/CLI.hpp>
#include <cstdio>

#include "data/text_io.h"
#include "label/labeler.h"
#include "runtime/atomic_file.h"
#include "runtime/device.h"
#include "runtime/error.h"
#include "trainers/cli/option_checks.h"

namespace vkp::cli {

namespace {

struct LabelCommandOptions {
  label::LabelOptions label;
  std::string device;
  bool no_masks = false;
  bool isotropic_edges = false;
  bool marker_subpix = false;
  std::string errors_csv;
};

std::string id_list(const std::vector<int>& ids) {
  std::string out;
  for (size_t i = 0; i < ids.size(); ++i) out += (i ? "," : "") + std::to_string(ids[i]);
  return out.empty() ? "none" : out;
}

void run_label(LabelCommandOptions& o) {
  o.label.masks = !o.no_masks;
  o.label.icp_edge_information = !o.isotropic_edges;
  o.label.features.marker_contour_refinement = !o.marker_subpix;
  if (!o.errors_csv.empty() && o.label.gt_path.empty())
    fail("label: --errors-csv {} needs --gt (the errors are against the ground truth)", o.errors_csv);
  o.label.progress = [](const std::string& line) {
    fmt::print("{}\n", line);
    std::fflush(stdout);
  };
  const label::LabelReport r = label::label_sequence(o.label, Device::open({.selector = o.device}));
  fmt::print("label: {} frames, {} odometry + {} loop-closure edges\n", r.im_ids.size(),
             r.edges.size() - size_t(r.loop_closures), r.loop_closures);
  fmt::print("label: frames without a feature fit (odometry by ICP alone): {}\n", id_list(r.icp_only_frames));
  fmt::print("label: frames without a marker: {}\n", id_list(r.few_marker_frames));
  for (const label::StagePoses& s : r.stages) fmt::print("label: stage '{}' {:.1f} s\n", s.name, s.seconds);
  if (!r.errors.empty()) fmt::print("\n{}\n", label::format_stage_table(r.errors));
  if (!o.errors_csv.empty()) {
    std::string csv = "stage,im_id,error_mm,error_deg,dx_mm,dy_mm,dz_mm\n";
    for (const label::StageErrors& e : r.errors)
      for (size_t i = 0; i < e.frame_translation_error_m.size(); ++i) {
        const Eigen::Vector3d d = e.frame_translation_error_m[i] * 1e3;
        csv += fmt::format("{},{},{:.4f},{:.5f},{:.4f},{:.4f},{:.4f}\n", e.name, r.im_ids[i], d.norm(),
                           e.frame_rotation_error_deg[i], d.x(), d.y(), d.z());
      }
    write_file_atomically(o.errors_csv, csv);
  }
  fmt::print("label: wrote {} in {:.1f} s (front end {:.1f} s, output {:.1f} s)\n", o.label.out_dir, r.seconds_total,
             r.seconds_front_end, r.seconds_output);
}

}  // namespace

void register_label(CLI::App& app) {
  static LabelCommandOptions o;
  auto* cmd = app.add_subcommand(
      "label",
      "Label every frame of an RGB-D sequence from its first frame's object poses: ArUco + SIFT features lifted "
      "with depth, RANSAC + point-to-plane ICP odometry, loop closures, pose graph and bundle adjustment (Ceres); "
      "writes scene_gt.json, scene_camera.json (recovered R_w2c/t_w2c), scene_gt_info.json, mask/, mask_visib/ "
      "(BOP). With --gt, prints trajectory and label errors of each stage.");
  cmd->add_option("scene", o.label.scene_dir, "BOP scene directory: rgb/, depth/, scene_camera.json")->required();
  cmd->add_option("--first-frame", o.label.first_frame_path,
                  "scene_gt.json-layout file with the first frame's object poses")
      ->required();
  cmd->add_option("--out", o.label.out_dir, "Output scene directory")->required()->check(output_dir());
  cmd->add_option("--models", o.label.models_dir, "Models directory (obj_XXXXXX.ply, mm; default SCENE/../../models)");
  cmd->add_option("--gt", o.label.gt_path, "Full ground-truth scene_gt.json: score each stage against it");
  cmd->add_flag("--no-masks", o.no_masks, "Write scene_gt.json and scene_camera.json only (no mask rendering)");
  cmd->add_option("--keyframe-stride", o.label.keyframe_stride, "Frames kept for loop closure: every N-th")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--loop-check-stride", o.label.loop_check_stride, "Look for loop closures every N frames")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--loop-min-gap", o.label.loop_min_gap, "Frames between the ends of a loop closure")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--sift-features", o.label.features.max_sift_features, "SIFT keypoints per frame")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--errors-csv", o.errors_csv, "With --gt: write every frame's camera pose error per stage here")
      ->check(output_file());
  cmd->add_flag("--isotropic-edges", o.isotropic_edges,
                "Pose-graph edges and bundle-adjustment priors with fixed sigmas instead of ICP's information shape");
  cmd->add_option("--ba-pixel-sigma", o.label.bundle.pixel_sigma,
                  "Bundle adjustment: SIFT keypoint position noise (px)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--ba-sift-reference-size", o.label.bundle.sift_reference_size_px,
                  "Bundle adjustment: SIFT keypoints larger than this (px) get a proportionally larger sigma (0: off)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--ba-depth-sigma", o.label.bundle.depth_sigma_fraction,
                  "Bundle adjustment: feature depth noise as a fraction of the depth")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--marker-subpix", o.marker_subpix,
                "ArUco corners by OpenCV's corner search (CORNER_REFINE_SUBPIX) instead of the fitted border lines");
  cmd->add_option("--ba-marker-pixel-sigma", o.label.bundle.marker_pixel_sigma,
                  "Bundle adjustment: ArUco corner position noise (px)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--ba-prior-weight", o.label.bundle.prior_weight,
                  "Bundle adjustment: weight of the pose-graph edges against the reprojection errors")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--device", o.device, "Device index or name substring (renders the masks)");
  cmd->callback([] { run_label(o); });
}

}  // namespace vkp::cli
