#!/usr/bin/env bash
# The main job: set-up and build, then RMTrack end to end on synthetic data the program generates itself:
#   1. `vkpose synth sequence`: continuous BOP-layout sequences of the 7 procedural objects, 4 scenes each with
#      their own trajectory, background and light (train split), and a held-out 100-frame sequence of object 6 on
#      a new trajectory (test split);
#   2. `vkpose train rmtrack` (demo config): every step renders each object at a freshly perturbed pose inside the
#      recorded step, crops the frame at the same window, and trains the ViT with DeepIM's point-matching loss;
#      its validation is one refinement on chunks of consecutive frames carved out of the training scenes and
#      never trained on (the test sequence is read only by step 3);
#   3. `vkpose track`: tracks the held-out sequence from 10 noisy first poses, each frame refined twice by the
#      network and then aligned to the frame in 3 render-and-compare steps by optical flow (not in the paper; see
#      the README), writes BOP CSV + overlay PNGs, and prints ADD(-S) / Proj2D for the network + alignment, the
#      network alone, the alignment alone and the initial pose held fixed, from the same starts.
# Extra arguments go to `vkpose train rmtrack` (e.g. --steps 300 for a quick look). VKPOSE_DEMO_DIR: output root.
# It runs on the machine's default Vulkan device; where that is lavapipe, on the system's Mesa, which runs this
# demo faster than Mesa 25's (docs/throughput.md; VKPOSE_LAVAPIPE=backports picks that one).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh vkpose_cli  # the command line only: the tests are not needed here
[ -n "${VKPOSE_LAVAPIPE:-}" ] && . scripts/lavapipe_env.sh
out="${VKPOSE_DEMO_DIR:-demo_output}"
data="$out/dataset"
mkdir -p "$out"
# The test split first: each run writes models/ for the objects it renders, and the train run lists them all.
./build/vkpose synth sequence --out "$data" --split test --objects 6 --frames 100 --size 320x240
./build/vkpose synth sequence --out "$data" --split train --objects 1 2 3 4 5 6 7 --scenes-per-object 4 --frames 60 \
  --size 320x240
# The demo config: 64x64 crops, ViT depth 2 x 128 (the paper's 14 x 384 is for GPUs), Adam 1e-3 with warm-up and
# cosine decay, perturbations a little wider than the tracking's first-frame noise and per-frame motion, and
# DeepIM's point-matching loss (one-iteration ADD(-S) < 0.1d after 800 steps: 38% vs 31% with the label MSE).
./build/vkpose train rmtrack --dataset "$data" --split train --model demo --steps 2500 --lr 1e-3 \
  --rotation-deg 10 --xy-m 0.015 --z-m 0.03 --loss point-matching --val-every 500 \
  --checkpoint "$out/rmtrack_demo.ckpt" --checkpoint-every 500 "$@"
# The first pose is as far off as the training perturbation (10 deg, 15 mm, 30 mm sigmas): from there the
# alignment alone loses some starts, and the network brings them into its reach.
./build/vkpose track --dataset "$data" --split test --scene 0 --weights "$out/rmtrack_demo.ckpt" \
  --iterations 2 --align 3 --init-noise 10,0.015,0.03 --starts 10 --compare --out "$out/track"
echo "overlay images: $out/track/overlays/"
