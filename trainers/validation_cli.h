#pragma once
// The validation-split options of the training commands (trainers/validation_split.h): --val-fraction and
// --val-chunk for every one, --val-scenes too for the BOP trainers.
#include <CLI/CLI.hpp>
#include <string>

#include "trainers/bop_pose_common.h"
#include "trainers/validation_split.h"

namespace vkp::cli {

// `frames` names what a chunk holds ("images", "frames").
inline void add_validation_carve_options(CLI::App& cmd, ValidationCarve& carve, const std::string& frames) {
  cmd.add_option("--val-fraction", carve.fraction,
                 "Share of the training " + frames + " held out for validation (selection) in chunks of consecutive " +
                     frames + " of a sequence, never trained on")
      ->check(CLI::Range(0.0, 0.9))
      ->capture_default_str();
  cmd.add_option("--val-chunk", carve.chunk, "Consecutive " + frames + " per validation chunk")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
}

inline void add_bop_validation_options(CLI::App& cmd, BopValidation& v) {
  add_validation_carve_options(cmd, v.carve, "images");
  cmd.add_option("--val-scenes", v.scenes,
                 "Validate on these whole scenes of the training split instead (not trained on)")
      ->delimiter(',');
}

}  // namespace vkp::cli
