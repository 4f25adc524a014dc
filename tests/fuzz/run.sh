#!/usr/bin/env bash
# Builds the reader fuzz targets (tests/fuzz/CMakeLists.txt, clang + libFuzzer + ASan + UBSan) and the reader and
# writer unit tests under ASan + UBSan into BUILD_DIR, runs those tests, replays every input under regressions/<target>/ (the crashes found so far, kept so they stay fixed), then fuzzes
# each target for SECONDS seconds from corpus/<target>/ (the seeds: small valid files). Exit status 1 on any
# crash, leak, sanitizer report or hang; libFuzzer's "crash-<hash>" file then sits in BUILD_DIR/findings/<target>/
# and belongs in regressions/<target>/ once fixed.
#   bash tests/fuzz/run.sh BUILD_DIR [SECONDS]        (SECONDS: default 20, or VKPOSE_FUZZ_SECONDS)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:?usage: run.sh BUILD_DIR [SECONDS]}"
seconds="${2:-${VKPOSE_FUZZ_SECONDS:-20}}"
mkdir -p "$build"
build="$(cd "$build" && pwd)"
cmake -S "$here" -B "$build" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo > "$build/configure.log"
cmake --build "$build" -j "${VKPOSE_FUZZ_JOBS:-1}" > "$build/build.log" || { tail -30 "$build/build.log"; exit 1; }
export TMPDIR="$build/tmp"
mkdir -p "$TMPDIR"
failed=0
if "$build/reader_tests" --gtest_brief=1 > "$build/reader_tests.log" 2>&1; then
  echo "reader tests under ASan + UBSan: $(grep -o '[0-9]* tests\? from [0-9]* test suites\? ran' "$build/reader_tests.log"), all passed"
else
  echo "reader tests under ASan + UBSan: FAILED"; tail -40 "$build/reader_tests.log"; failed=1
fi
for target in bop_json results_csv safetensors events ply; do
  exe="$build/fuzz_$target"
  if compgen -G "$here/regressions/$target/*" > /dev/null; then
    if ! "$exe" -runs=0 "$here/regressions/$target" > "$build/$target.regressions.log" 2>&1; then
      echo "fuzz $target: a regression input fails again:"; tail -20 "$build/$target.regressions.log"; failed=1
      continue
    fi
  fi
  corpus="$build/corpus/$target"
  findings="$build/findings/$target"
  mkdir -p "$corpus" "$findings"
  if "$exe" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
       -artifact_prefix="$findings/" "$corpus" "$here/corpus/$target" > "$build/$target.log" 2>&1; then
    echo "fuzz $target: $(grep -o 'stat::number_of_executed_units: *[0-9]*' "$build/$target.log" | grep -o '[0-9]*$') inputs in ${seconds} s, no finding"
  else
    echo "fuzz $target: FINDING (kept in $findings):"; tail -30 "$build/$target.log"; failed=1
  fi
done
exit $failed
