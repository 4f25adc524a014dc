#!/usr/bin/env bash
# Configures and builds vkpose into build/ (Release with debug info), two jobs: the machines have 2 cores.
# Arguments name the targets to build (default: all, the tests included); the demo builds only `vkpose_cli`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=RelWithDebInfo > /dev/null
cmake --build build -j 2 ${1:+--target "$@"}
