#!/usr/bin/env bash
# The test command: set-up, build, then the whole suite on lavapipe with the validation layer on.
# CTest also re-runs the op harness with the GPU kernel variants (VKPOSE_KERNEL_PROFILE=gpu) and with
# subgroup size 4 (LP_NATIVE_VECTOR_WIDTH=128).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
cd build
# Tests run on the CPU driver even where a GPU exists, so results are the same on every machine.
export VK_ICD_FILENAMES=${VK_ICD_FILENAMES:-/usr/share/vulkan/icd.d/lvp_icd.x86_64.json}
export XDG_CACHE_HOME=${XDG_CACHE_HOME:-$PWD/cache}
ctest --output-on-failure -j 2 --timeout 600
