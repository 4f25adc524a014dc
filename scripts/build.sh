#!/usr/bin/env bash
# Configures and builds vkpose into build/ (Release with debug info), two jobs: the machines have 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" > /dev/null
cmake --build build -j 2
