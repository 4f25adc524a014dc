#!/usr/bin/env bash
# The test command: set-up, build, then the whole suite on lavapipe with the validation layer on.
# CTest also re-runs the op harness with the GPU kernel variants (VKPOSE_KERNEL_PROFILE=gpu) and with
# subgroup size 4 (LP_NATIVE_VECTOR_WIDTH=128).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
cd build
# Tests run on the CPU driver even where a GPU exists, so results are the same on every machine: the system's
# lavapipe by default (Debian 12: Mesa 22.3); VKPOSE_LAVAPIPE=backports runs them on Mesa 25's (faster convolutions,
# but several times the shader compile time on an empty cache; docs/throughput.md).
. ../scripts/lavapipe_env.sh
export XDG_CACHE_HOME=${XDG_CACHE_HOME:-$PWD/cache}
ctest --output-on-failure -j 2 --timeout 600
