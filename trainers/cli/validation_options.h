#pragma once
// The validation-split options of the training commands (trainers/common/validation_split.h): --val-fraction and
// --val-chunk for every one, --val-scenes too for the BOP trainers.
#include <CLI/CLI.hpp>
#include <string>

#include "trainers/bop_pose/common.h"
#include "trainers/common/validation_split.h"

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
      ->delimiter(',')
      ->check(CLI::NonNegativeNumber);
}

// The split options of the BOP trainers: --max-train / --max-val / --max-test (of `items`, "crops" or "images"),
// the training and test splits, and the validation split's options.
inline void add_bop_split_options(CLI::App& cmd, const std::string& items, int& max_train, int& max_val, int& max_test,
                                  std::string& train_split, std::string& test_split, BopValidation& v) {
  cmd.add_option("--max-train", max_train, "At most this many training " + items + " (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--max-val", max_val, "At most this many validation " + items + ", evenly spread (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--max-test", max_test, "At most this many test " + items + " (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--train-split", train_split, "Training split (the validation images are carved out of it)")
      ->capture_default_str();
  cmd.add_option("--test-split", test_split,
                 "Test split, scored once after training (absent: 20% of the training images, in chunks)")
      ->capture_default_str();
  add_bop_validation_options(cmd, v);
}

}  // namespace vkp::cli
