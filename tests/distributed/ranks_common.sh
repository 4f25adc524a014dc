# Sourced by the mpirun test scripts of this folder with their arguments: the vkpose executable, mpirun and an
# output folder, made empty.
set -euo pipefail
vkpose=$1
mpirun=$2
out=$3
rm -rf "$out"
mkdir -p "$out"
