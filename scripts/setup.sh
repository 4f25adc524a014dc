#!/usr/bin/env bash
# Installs every Debian package vkpose needs. Idempotent: a second run only checks (about a second).
set -euo pipefail

packages=(
  build-essential cmake pkg-config git
  mesa-vulkan-drivers libvulkan-dev vulkan-validationlayers vulkan-tools  # lavapipe, loader, validation layer
  glslang-tools spirv-tools                                              # GLSL -> SPIR-V at build time
  libeigen3-dev libfmt-dev libcli11-dev nlohmann-json3-dev
  libopencv-dev libopencv-contrib-dev libassimp-dev libnanoflann-dev  # contrib: ArUco (vkpose label)
  libceres-dev                                                           # pose graph + bundle adjustment (vkpose label)
  libgtest-dev libgmock-dev
  clang libclang-rt-14-dev                                               # the readers' fuzz targets (tests/fuzz)
  openmpi-bin libopenmpi-dev                                             # data-parallel training (mpirun -np N)
  libopenblas-dev libopenblas0-pthread                                   # the CPU yardstick of bench gemm
  python3-numpy python3-torch python3-torchvision                        # PyTorch agreement test, bench resnet50
)

SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
else
  echo "setup: installing ${missing[*]}"
  if ! $SUDO apt-get install -y --no-install-recommends "${missing[@]}"; then
    $SUDO apt-get update
    $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
  fi
fi

# Mesa 25's lavapipe from Debian's own backports, beside the system's Mesa 22.3 (which stays the default of
# every other Vulkan program). It runs vkpose up to 2x faster; scripts/lavapipe.sh picks one of the two.
# VKPOSE_BACKPORTS_LAVAPIPE=0 skips this step; without network access it warns and goes on.
bash "$(dirname "$0")/install_backports_lavapipe.sh" || echo "setup: Mesa 25 lavapipe not installed; vkpose runs on the system's lavapipe"
