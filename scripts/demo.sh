#!/usr/bin/env bash
# The main job: set-up, build, then a small training run on synthetic data the program generates itself.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
./build/vkpose train mlp "$@"
