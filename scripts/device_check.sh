#!/usr/bin/env bash
# One prepared run for a machine with a GPU and a tight time budget (at most 10 minutes a command, about 15 in
# all): it lists the devices, runs the op harness in both kernel profiles, the benchmarks (gemm, vit, resnet50,
# render, rmtrack) and a fixed-length paper-size RMTrack training plus tracking, and appends every figure to one
# results file as it arrives, so a run cut short still leaves what it measured. Each step has its own time
# limit; a failed or timed-out step is recorded as such and the run goes on.
#
#   scripts/device_check.sh [--quick] [--results FILE] [--budget SECONDS] [--no-build]
#
# --quick: tiny sizes, minutes on lavapipe; CTest runs it so (scripts.device_check_quick), so the script is known
#          to work before a GPU sees it.
# --results: the results file (default: $OUT/device_check.txt when OUT is set, else device_check.txt).
# --budget: the whole run's seconds (default 840); a step starts only while enough of it is left.
# --no-build: use build/vkpose and build/tests/vkpose_tests as they are.
# VKPOSE_DEVICE picks the device (default: discrete > integrated > CPU); VKPOSE_BIN_DIR: where the binaries are.
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"

quick=0 build=1 budget=840
results="${OUT:+$OUT/}device_check.txt"
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) quick=1 ;;
    --no-build) build=0 ;;
    --results) results="$2"; shift ;;
    --budget) budget="$2"; shift ;;
    -h|--help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "device_check: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
case "$budget" in ''|*[!0-9]*) echo "device_check: --budget takes whole seconds, got '$budget'" >&2; exit 2 ;; esac
# Paths given relative to where the script was started, before moving to the source tree.
results=$(realpath -m "$results")
bin=$(realpath -m "${VKPOSE_BIN_DIR:-$root/build}")
cd "$root"
start=$(date +%s)
mkdir -p "$(dirname "$results")"
: > "$results"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
failures=0

note() { echo "$*" | tee -a "$results"; }
left() { echo $(( budget - ($(date +%s) - start) )); }

# step NAME LIMIT_SECONDS COMMAND...: runs the command within min(LIMIT, what is left), its output into the
# results file under a header, with the exit status and the seconds it took.
step() {
  local name="$1" limit="$2"
  shift 2
  local remaining
  remaining=$(left)
  if [ "$remaining" -lt 20 ]; then
    note "== $name: skipped, ${remaining} s of the budget left"
    failures=$((failures + 1))
    return
  fi
  [ "$limit" -gt "$remaining" ] && limit=$remaining
  note "== $name (limit ${limit} s): $*"
  local t0 rc
  t0=$(date +%s)
  timeout --kill-after=10 "$limit" "$@" > "$work/out.txt" 2>&1
  rc=$?
  tail -n 60 "$work/out.txt" >> "$results"
  if [ $rc -eq 0 ]; then
    note "-- $name: ok in $(( $(date +%s) - t0 )) s"
  else
    [ $rc -eq 124 ] || [ $rc -eq 137 ] && note "-- $name: TIMED OUT after ${limit} s" || note "-- $name: FAILED (exit $rc)"
    tail -n 15 "$work/out.txt" >&2
    failures=$((failures + 1))
  fi
}

note "vkpose device check, $(date -u +%Y-%m-%dT%H:%M:%SZ), $( [ $quick -eq 1 ] && echo quick || echo full ) run, budget ${budget} s"
note "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown); host: $(nproc) cores, $(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo)"
if [ $build -eq 1 ]; then
  step build 420 bash scripts/build.sh vkpose_cli vkpose_tests
fi
vkpose="$bin/vkpose"
tests="$bin/tests/vkpose_tests"
[ -x "$vkpose" ] || { note "device_check: $vkpose is missing (build first, or set VKPOSE_BIN_DIR)"; exit 1; }
command -v nvidia-smi > /dev/null && step nvidia-smi 20 nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
step devices 30 "$vkpose" devices

if [ $quick -eq 1 ]; then
  harness_filter='Ops/*/*matmul*:Ops/*/*conv2d_1x1*'
  gemm=(--sizes 64,96 --no-vit --repeats 1)
  vit=(--depth 1 --tokens 16 --batch 1 --repeats 1 --no-torch)
  resnet=(--batch 2 --size 32 --repeats 1 --no-torch --no-batch1 --no-conv-shapes --no-profile)
  render=(--sizes 112 --batches 1 --repeats 1 --no-graphics --no-bop)
  rmtrack=(--model demo --batch 1 --repeats 1 --no-torch)
  frames=12 size=160x120 steps=3 model=(--model demo --depth 1) batch=2 track_frames=(--iterations 1 --align 0)
else
  harness_filter='Ops/*'
  gemm=(--repeats 5)
  vit=(--repeats 5)
  resnet=(--repeats 5)
  render=(--repeats 5)
  rmtrack=(--repeats 5)
  frames=60 size=640x480 steps=300 model=(--model paper) batch=8 track_frames=(--iterations 2 --align 3)
fi

# The op harness (forward against the float64 CPU reference, gradients against its finite differences).
for profile in gpu cpu; do
  if [ -x "$tests" ]; then
    step "op harness, $profile kernels" 240 env VKPOSE_KERNEL_PROFILE=$profile "$tests" --gtest_filter="$harness_filter" \
      --gtest_brief=1
  else
    note "== op harness, $profile kernels: skipped, $tests is missing"
    failures=$((failures + 1))
  fi
done

step "bench gemm" 120 "$vkpose" bench gemm "${gemm[@]}"
step "bench vit" 150 "$vkpose" bench vit "${vit[@]}"
step "bench resnet50" 150 "$vkpose" bench resnet50 "${resnet[@]}"
step "bench render" 90 "$vkpose" bench render "${render[@]}"
step "bench rmtrack" 150 "$vkpose" bench rmtrack "${rmtrack[@]}"

# A fixed-length training run and tracking on synthetic sequences the program writes itself.
data="$work/dataset"
step "synth" 120 bash -c "'$vkpose' synth sequence --out '$data' --split test --objects 6 --frames $frames --size $size &&
  '$vkpose' synth sequence --out '$data' --split train --objects 1 2 6 --scenes-per-object 1 --frames $frames --size $size"
step "train rmtrack" 300 "$vkpose" train rmtrack --dataset "$data" --split train "${model[@]}" --batch $batch \
  --steps $steps --loss point-matching --val-every 0 --val-frames 8 --checkpoint "$work/rmtrack.ckpt"
step "track" 120 "$vkpose" track --dataset "$data" --split test --scene 0 --weights "$work/rmtrack.ckpt" \
  "${track_frames[@]}" --no-overlays --out "$work/track"

note "device check done in $(( $(date +%s) - start )) s, $failures step(s) failed or skipped; results: $results"
[ $failures -eq 0 ]
