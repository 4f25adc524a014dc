#!/usr/bin/env bash
# `mpirun -np 2 vkpose train rmtrack` (test ddp.rmtrack): the renderer inside each rank's step, the global batch of 4
# split 2 + 2, BatchNorm on the global batch (--sync-bn): one output stream, one checkpoint, and the losses of a
# one-process run at the same global batch. Arguments: the vkpose executable, mpirun, an output folder.
set -euo pipefail
vkpose=$1
mpirun=$2
out=$3
rm -rf "$out"
mkdir -p "$out"
"$vkpose" synth sequence --out "$out/data" --split train --objects 6 --frames 8 --size 160x120 > /dev/null
train=(train rmtrack --dataset "$out/data" --depth 1 --width 64 --input-size 32 --steps 6 --batch 4 --val-fraction 0
       --sync-bn)
"$vkpose" "${train[@]}" --checkpoint "$out/one.ckpt" > "$out/one.txt"
"$mpirun" -np 2 "$vkpose" "${train[@]}" --checkpoint "$out/two.ckpt" > "$out/two.txt"
test "$(grep -c '^loss: ' "$out/two.txt")" -eq 1
grep -q '^data-parallel: 2 ranks, 2 samples each per step' "$out/two.txt"
test -s "$out/two.ckpt"
# loss: initial A, final B, mean of the last N steps C (predicting no change: D)
read -r -a one <<< "$(sed -n 's/^loss: initial \([0-9.e+-]*\), final \([0-9.e+-]*\), mean of the last [0-9]* steps \([0-9.e+-]*\) (predicting no change: \([0-9.e+-]*\))$/\1 \2 \3 \4/p' "$out/one.txt")"
read -r -a two <<< "$(sed -n 's/^loss: initial \([0-9.e+-]*\), final \([0-9.e+-]*\), mean of the last [0-9]* steps \([0-9.e+-]*\) (predicting no change: \([0-9.e+-]*\))$/\1 \2 \3 \4/p' "$out/two.txt")"
test "${#one[@]}" -eq 4 && test "${#two[@]}" -eq 4
for i in 0 1 2 3; do
  awk -v a="${one[$i]}" -v b="${two[$i]}" 'BEGIN { d = a - b; if (d < 0) d = -d; r = d / (a < 0 ? -a : a);
    printf "loss figure %d: one rank %s, two ranks %s, relative difference %.3g\n", '"$i"', a, b, r; exit !(r < 1e-3) }'
done
echo "rmtrack_ranks: the two-rank run matches the one-rank run"
