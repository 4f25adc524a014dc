#!/usr/bin/env bash
# The test command: set-up, build, then the whole suite on lavapipe with the validation layer on.
# CTest also re-runs the op harness with the GPU kernel variants (VKPOSE_KERNEL_PROFILE=gpu) and with
# subgroup size 4 (LP_NATIVE_VECTOR_WIDTH=128).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
cd build
# Tests run on the CPU driver even where a GPU exists, so results are the same on every machine: by default the
# system's lavapipe (Debian 12: Mesa 22.3); VKPOSE_LAVAPIPE=backports runs them on Mesa 25's from
# scripts/install_backports_lavapipe.sh (faster kernels, but about 5x the shader compile time on an empty cache).
case "${VKPOSE_LAVAPIPE:-system}" in
  system) icd=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json ;;
  backports) icd=/etc/vulkan/icd.d/vkpose_lvp_backports.x86_64.json ;;
  *) echo "test.sh: VKPOSE_LAVAPIPE must be 'system' or 'backports', got '$VKPOSE_LAVAPIPE'" >&2; exit 2 ;;
esac
[ -f "$icd" ] || { echo "test.sh: $icd is missing (scripts/install_backports_lavapipe.sh installs Mesa 25's)" >&2; exit 2; }
export VK_ICD_FILENAMES=${VK_ICD_FILENAMES:-$icd}
export XDG_CACHE_HOME=${XDG_CACHE_HOME:-$PWD/cache}
ctest --output-on-failure -j 2 --timeout 600
