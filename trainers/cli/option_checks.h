#pragma once
// Checks of the command line beyond CLI11's own (CLI::PositiveNumber, CLI::Range, ...), run when it is parsed.
//
// Output options (--checkpoint, --metrics, --out, ...) are checked when the command line is parsed, before any
// work: a missing folder is made, and it must take a new file (runtime/atomic_file.h, prepare_output_*). A run
// then never trains for an hour to fail on where it writes; CLI11 names the option in the error.
#include <CLI/CLI.hpp>
#include <cmath>
#include <string>

#include "runtime/atomic_file.h"
#include "runtime/error.h"

namespace vkp::cli {

inline CLI::Validator output_file() {
  return CLI::Validator(
      [](std::string& path) -> std::string {
        try {
          prepare_output_file(path);
        } catch (const Error& e) {
          return e.what();
        }
        return {};
      },
      "FILE (written)");
}

inline CLI::Validator output_dir() {
  return CLI::Validator(
      [](std::string& dir) -> std::string {
        try {
          prepare_output_dir(dir);
        } catch (const Error& e) {
          return e.what();
        }
        return {};
      },
      "DIR (written)");
}

// A finite number: CLI11 reads "nan" and "inf" as doubles, which would reach a pose or a size unnoticed.
inline CLI::Validator finite_number() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v) || !std::isfinite(v)) return "'" + text + "' is not a finite number";
        return {};
      },
      "FINITE");
}

}  // namespace vkp::cli
