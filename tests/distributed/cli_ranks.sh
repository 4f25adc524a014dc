#!/usr/bin/env bash
# `mpirun -np 2 vkpose ...` end to end (test ddp.cli): each rank's device, one output stream, a killed rank, a hung
# rank. Arguments: the vkpose executable, mpirun, an output folder.
source "$(dirname "$0")/ranks_common.sh" "$@"

# The pid of the vkpose process that is rank $1 of the job (Open MPI puts the rank in each process's environment).
rank_pid() {
  for pid in $(pgrep -f "$vkpose train mlp"); do
    if tr '\0' '\n' < "/proc/$pid/environ" 2> /dev/null | grep -qx "OMPI_COMM_WORLD_RANK=$1"; then
      echo "$pid"
      return 0
    fi
  done
  return 1
}

wait_for_file() {
  for _ in $(seq 1 600); do
    [ -s "$1" ] && return 0
    sleep 0.2
  done
  echo "cli_ranks: $1 did not appear within 120 s" >&2
  return 1
}

# Each rank's device, printed once by rank 0.
"$mpirun" -np 2 "$vkpose" devices > "$out/devices.txt"
grep -q '^rank 0 (node-local rank 0 of 2): \[' "$out/devices.txt"
grep -q '^rank 1 (node-local rank 1 of 2): \[' "$out/devices.txt"

# One progress stream and one result, from rank 0; the checkpoint written once.
"$mpirun" -np 2 "$vkpose" train mlp --steps 60 --batch 32 --checkpoint "$out/two.safetensors" > "$out/two.txt"
test "$(grep -c '^device: ' "$out/two.txt")" -eq 1
test "$(grep -c '^loss: ' "$out/two.txt")" -eq 1
grep -q '^data-parallel: 2 ranks, 16 samples each per step' "$out/two.txt"
test -s "$out/two.safetensors"
# A global batch that does not divide among the ranks is refused, naming both.
if "$mpirun" -np 2 "$vkpose" train mlp --steps 2 --batch 33 > /dev/null 2> "$out/odd.err"; then
  echo "cli_ranks: --batch 33 on 2 ranks was accepted" >&2
  exit 1
fi
grep -q 'batch 33 (the global batch) does not divide among 2 ranks' "$out/odd.err"

# A command that does not run data-parallel is refused under mpirun, not run once per rank.
if "$mpirun" -np 2 "$vkpose" track --help > /dev/null 2> "$out/track.err"; then
  echo "cli_ranks: track ran under mpirun" >&2
  exit 1
fi
grep -q "'vkpose track' does not run data-parallel" "$out/track.err"

# A killed rank ends the job (mpirun names it); the last checkpoint stays intact and one rank resumes from it.
"$mpirun" -np 2 "$vkpose" train mlp --steps 20000 --checkpoint-every 100 --checkpoint "$out/kill.safetensors" \
  > "$out/kill.txt" 2> "$out/kill.err" &
job=$!
wait_for_file "$out/kill.safetensors"
kill -9 "$(rank_pid 1)"
if wait "$job"; then
  echo "cli_ranks: the job went on after rank 1 was killed" >&2
  exit 1
fi
grep -q 'rank 1' "$out/kill.err"
"$vkpose" train mlp --steps 20000 --resume "$out/kill.safetensors" > "$out/resume.txt"
grep -q '^resuming from ' "$out/resume.txt"
grep -q '^loss: step [1-9][0-9]*01 ' "$out/resume.txt"

# hang_job NAME RANKS STOPPED [train options]: starts `train mlp` on RANKS ranks, stops rank STOPPED (SIGSTOP) once
# the first checkpoint is written, and checks that the job fails instead of going on; its stderr is $out/NAME.err.
hang_job() {
  local name=$1 ranks=$2 stopped=$3
  shift 3
  VKPOSE_MPI_TIMEOUT=3 "$mpirun" -np "$ranks" "$vkpose" train mlp --steps 20000 --checkpoint-every 100 "$@" \
    --checkpoint "$out/$name.safetensors" > "$out/$name.txt" 2> "$out/$name.err" &
  local job=$!
  wait_for_file "$out/$name.safetensors"
  kill -STOP "$(rank_pid "$stopped")"
  if wait "$job"; then
    echo "cli_ranks: the job went on while rank $stopped hung" >&2
    exit 1
  fi
}

# A rank that hangs (stopped): the other fails after VKPOSE_MPI_TIMEOUT naming itself, the wait and (by a roll call)
# the rank that hangs, and the job ends.
hang_job hang 2 1
grep -q 'rank 0 of 2: .*did not answer within 3 s (VKPOSE_MPI_TIMEOUT); rank 1 did not answer a roll call' \
  "$out/hang.err"
# Three ranks, the last one stopped: the roll call names it, and not rank 1, which waits in the same all-reduce.
hang_job hang3 3 2 --batch 48
grep -q '; rank 2 did not answer a roll call' "$out/hang3.err"
if grep '^vkpose: error: ' "$out/hang3.err" | grep -v '; rank 2 did not answer a roll call within 3 s'; then
  echo "cli_ranks: the roll call named another rank than 2" >&2
  exit 1
fi
echo "cli_ranks: all checks passed"
