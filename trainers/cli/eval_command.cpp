// `vkpose eval bop|relocalization`: scores estimates against a dataset's ground truth (data/pose_eval.h), prints the
// paper-style table and writes report.json plus the PNG plots.
#include <CLI/CLI.hpp>
#include <filesystem>

#include "data/pose_eval.h"
#include "runtime/error.h"
#include "trainers/cli/option_checks.h"

namespace vkp::cli {

namespace {

struct EvalBopOptions {
  std::string dataset, split = "test", results, out;
  std::vector<int> symmetric;
  bool symmetric_given = false;
  double min_visib_fract = 0.0;
};

struct EvalRelocOptions {
  std::string ground_truth, predicted, format, out;
  double time_tolerance_s = 1e-3;
};

void run_eval_bop(const EvalBopOptions& o) {
  metrics::EvalConfig config;
  config.symmetric_obj_ids.insert(o.symmetric.begin(), o.symmetric.end());
  const auto estimates = bop::read_results_csv(o.results);
  const eval::BopEvalSummary s =
      eval::evaluate_bop(o.dataset, o.split, estimates, config, !o.symmetric_given, o.min_visib_fract);
  fmt::print("{} ({}): {} instances, {} estimated, {} missed", o.dataset, o.split, s.instances, s.matched, s.missed);
  if (o.min_visib_fract > 0)
    fmt::print("; {} instances below visib_fract {:g} ignored", s.ignored_instances, o.min_visib_fract);
  fmt::print("; {} estimates left out (beyond the top n of their image and object, or no instance)\n",
             s.unmatched_estimates);
  fmt::print(
      "rates: the BOP toolkit's per-threshold matching; errors, AUCs and plots: one fixed assignment "
      "(least ADD(-S))\n");
  fmt::print("{}", s.report.table());
  if (!o.out.empty()) {
    std::filesystem::create_directories(o.out);
    s.report.write_json((std::filesystem::path(o.out) / "report.json").string());
    eval::write_bop_plots(o.out, s);
    fmt::print("wrote report.json and the plots to {}\n", o.out);
  }
}

void run_eval_relocalization(const EvalRelocOptions& o) {
  const auto gt = eval::read_camera_poses(o.ground_truth, o.format);
  const auto pred = eval::read_camera_poses(o.predicted, o.format);
  const eval::RelocalizationSummary s = eval::evaluate_relocalization(gt, pred, o.format, o.time_tolerance_s);
  fmt::print("{}: {} ground-truth poses, {} predicted, {} missed\n", o.ground_truth, s.ground_truth, s.matched,
             s.missed);
  const metrics::ObjectReport& r = s.report.all;
  fmt::print("translation error (m): median {:.4f}, mean {:.4f}, RMSE {:.4f}\n", r.translation_m.median,
             r.translation_m.mean, r.translation_m.rms);
  fmt::print("rotation error 2*acos(|<q,q^>|) (deg): median {:.3f}, mean {:.3f}, RMSE {:.3f}\n", r.rotation_deg.median,
             r.rotation_deg.mean, r.rotation_deg.rms);
  if (!o.out.empty()) {
    std::filesystem::create_directories(o.out);
    s.report.write_json((std::filesystem::path(o.out) / "report.json").string());
    eval::write_relocalization_plots(o.out, s);
    fmt::print("wrote report.json and the plots to {}\n", o.out);
  }
}

}  // namespace

void register_eval_rmtrack(CLI::App& eval);  // eval_rmtrack_command.cpp

void register_eval(CLI::App& app) {
  auto* eval_cmd = app.add_subcommand("eval", "Score pose estimates against a dataset's ground truth");
  eval_cmd->require_subcommand(1);
  register_eval_rmtrack(*eval_cmd);
  {
    static EvalBopOptions o;
    auto* cmd = eval_cmd->add_subcommand(
        "bop", "BOP results CSV vs a split's scene_gt: ADD, ADD-S, ADD(-S), Proj2D, AUC, 5cm5deg, t/R errors");
    cmd->add_option("--dataset", o.dataset, "BOP dataset root (models/, <split>/)")->required();
    cmd->add_option("--split", o.split, "Split directory")->capture_default_str();
    cmd->add_option("--results", o.results, "Results CSV (scene_id,im_id,obj_id,score,R,t,time)")->required();
    auto* sym = cmd->add_option("--symmetric", o.symmetric,
                                "Object ids scored with ADD-S in ADD(-S) (default: those with symmetries in "
                                "models_info.json)")
                    ->delimiter(',');
    cmd->add_option("--min-visib", o.min_visib_fract,
                    "Instances with a smaller visib_fract (scene_gt_info.json) are neither counted nor matched "
                    "(BOP19's test targets: 0.1)")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 1.0));
    cmd->add_option("--out", o.out, "Directory for report.json and the PNG plots")->check(output_dir());
    cmd->callback([sym] {
      o.symmetric_given = sym->count() > 0;
      run_eval_bop(o);
    });
  }
  {
    static EvalRelocOptions o;
    auto* cmd = eval_cmd->add_subcommand(
        "relocalization",
        "Camera poses vs ground truth (same file format): median / mean / RMSE translation and rotation");
    cmd->add_option("--gt", o.ground_truth, "Ground truth: dataset_test.txt or groundtruth.txt")->required();
    cmd->add_option("--pred", o.predicted, "Predictions in the same format")->required();
    cmd->add_option("--format", o.format, "cambridge (match by image) or events (match by timestamp)")
        ->required()
        ->check(CLI::IsMember({"cambridge", "events"}));
    cmd->add_option("--time-tolerance", o.time_tolerance_s, "events: largest timestamp difference (s)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    cmd->add_option("--out", o.out, "Directory for report.json and the PNG plots")->check(output_dir());
    cmd->callback([] { run_eval_relocalization(o); });
  }
}

}  // namespace vkp::cli
