#!/usr/bin/env bash
# `mpirun -np 2 vkpose train rmtrack` (test ddp.rmtrack): the renderer inside each rank's step, the global batch of 4
# split 2 + 2, BatchNorm on the global batch (--sync-bn): one output stream, one checkpoint, and the losses of a
# one-process run at the same global batch, and so do the validation's figures (each rank scores a share of the
# held-out frames and the sums are added up). Arguments: the vkpose executable, mpirun, an output folder.
source "$(dirname "$0")/ranks_common.sh" "$@"
"$vkpose" synth sequence --out "$out/data" --split train --objects 6 --frames 20 --size 160x120 > /dev/null
train=(train rmtrack --dataset "$out/data" --depth 1 --width 64 --input-size 32 --steps 6 --batch 4 --val-fraction 0.5
       --val-frames 7 --sync-bn)
"$vkpose" "${train[@]}" --checkpoint "$out/one.ckpt" > "$out/one.txt"
"$mpirun" -np 2 "$vkpose" "${train[@]}" --checkpoint "$out/two.ckpt" > "$out/two.txt"
test "$(grep -c '^loss: ' "$out/two.txt")" -eq 1
grep -q '^data-parallel: 2 ranks, 2 samples each per step' "$out/two.txt"
test -s "$out/two.ckpt"
# The loss line, then the validation line.
same=(python3 "$(dirname "$0")/same_figures.py")
"${same[@]}" --pattern '^loss: ' --rtol 1e-3 "$out/one.txt" "$out/two.txt"
"${same[@]}" --pattern '^validation at step ' --rtol 1e-2 --atol 0.01 "$out/one.txt" "$out/two.txt"
echo "rmtrack_ranks: the two-rank run matches the one-rank run"
