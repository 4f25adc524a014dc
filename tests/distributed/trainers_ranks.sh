#!/usr/bin/env bash
# `mpirun -np 2 vkpose train poselectr|stpose|event-pose --sync-bn` (test ddp.trainers): the ResNet50-backed trainers
# on two ranks (then camera-pose's run), the global batch of 4 split 2 + 2 with BatchNorm on the global batch, against one rank at the same batch:
# every epoch's mean loss and validation figures, and one checkpoint and one results folder written (by rank 0).
# Arguments: the vkpose executable, mpirun, an output folder.
source "$(dirname "$0")/ranks_common.sh" "$@"
"$vkpose" synth bop --out "$out/bop" --objects 1 6 --images 12 --objects-per-image 2 --size 160x120 > /dev/null
# One epoch of two steps: Adam's first steps move each weight by about the learning rate in the direction of its
# gradient's sign, so the round-off of a near-zero gradient changes later steps by more than round-off; one update
# keeps the comparison at float precision. Without --sync-bn the first loss differs by about 1%.
train=(train poselectr --data "$out/bop" --image-size 32 --batch 4 --epochs 1 --steps-per-epoch 2 --sync-bn)
"$vkpose" "${train[@]}" --checkpoint "$out/one.ckpt" --out "$out/one" > "$out/one.txt"
"$mpirun" -np 2 "$vkpose" "${train[@]}" --checkpoint "$out/two.ckpt" --out "$out/two" > "$out/two.txt"
grep -q '^data-parallel: 2 ranks, 2 samples each per step' "$out/two.txt"
test "$(grep -c '^epoch 1: ' "$out/two.txt")" -eq 1
test -s "$out/two.ckpt" && test -s "$out/two/report.json"
# epoch N: mean loss, lr; validation ADD(-S) < 0.1 d, medians ... (the epoch's seconds, the last number, aside):
# the loss to 1e-4, the validation figures (after two updates) to 1%.
same=(python3 "$(dirname "$0")/same_figures.py" --pattern '^epoch [0-9]*: ')
"${same[@]}" --numbers 1 --rtol 1e-4 "$out/one.txt" "$out/two.txt"
"${same[@]}" --rtol 1e-2 --skip 1 "$out/one.txt" "$out/two.txt"

# STPose: three steps at a learning rate too small to move the weights, so that every step's loss (the forward of
# three different global batches, BatchNorm and the queries' weights) compares at float precision; then one update at
# the paper's rate, whose loss after one AdamW step differs by about 0.4% (the round-off of an update grows through
# the deformable attention and the token selection; the validation after it differs by several %), compared to 1%.
train=(train stpose --data "$out/bop" --image-size 64 --batch 4 --sync-bn)
"$vkpose" "${train[@]}" --epochs 3 --steps-per-epoch 1 --lr 1e-9 > "$out/stpose_still_one.txt"
"$mpirun" -np 2 "$vkpose" "${train[@]}" --epochs 3 --steps-per-epoch 1 --lr 1e-9 > "$out/stpose_still_two.txt"
"${same[@]}" --rtol 1e-3 --skip 1 "$out/stpose_still_one.txt" "$out/stpose_still_two.txt"
"$vkpose" "${train[@]}" --epochs 1 --steps-per-epoch 2 --out "$out/stpose_one" > "$out/stpose_one.txt"
"$mpirun" -np 2 "$vkpose" "${train[@]}" --epochs 1 --steps-per-epoch 2 --out "$out/stpose_two" > "$out/stpose_two.txt"
test -s "$out/stpose_two/report.json"
"${same[@]}" --numbers 1 --rtol 1e-2 "$out/stpose_one.txt" "$out/stpose_two.txt"
"$vkpose" synth events --out "$out/events" --duration 0.6 --size 120x90 > /dev/null
# The event-pose transformer: an epoch (17 steps) at a learning rate too small to move the weights, every figure to
# 1e-3; then at its own rate, the training loss to 1% (17 Adam steps amplify round-off as above).
train=(train event-pose --data "$out/events" --demo --image-size 32 --batch 4 --epochs 1 --sync-bn)
"$vkpose" "${train[@]}" --lr 1e-9 > "$out/events_still_one.txt"
"$mpirun" -np 2 "$vkpose" "${train[@]}" --lr 1e-9 > "$out/events_still_two.txt"
# epoch N  loss L  validation V  lr R  S s (the lr and the seconds aside)
same_epoch=(python3 "$(dirname "$0")/same_figures.py" --pattern '^epoch ')
"${same_epoch[@]}" --rtol 1e-3 --skip 2 "$out/events_still_one.txt" "$out/events_still_two.txt"
"$vkpose" "${train[@]}" > "$out/events_one.txt"
"$mpirun" -np 2 "$vkpose" "${train[@]}" > "$out/events_two.txt"
"${same_epoch[@]}" --numbers 1 --rtol 1e-2 "$out/events_one.txt" "$out/events_two.txt"

# The camera-pose CNN: dropout draws other masks on each rank (as it should), so no comparison with one rank; the
# run completes with one output stream and rank 0's model file and predictions.
"$vkpose" synth landmarks --out "$out/cam" --frames 12 --train-sequences 1 --test-sequences 1 --size 96x64 > /dev/null
"$mpirun" -np 2 "$vkpose" train camera-pose --data "$out/cam" --demo --image-size 32 --epochs 2 --batch 4 \
  --vgg-finetune-epochs 1 --model "$out/cam/model.safetensors" --predictions "$out/cam/predictions.txt" \
  > "$out/cam.txt"
test "$(grep -c '^device: ' "$out/cam.txt")" -eq 1
grep -q '^data-parallel: 2 ranks, 2 samples each per step' "$out/cam.txt"
test -s "$out/cam/model.safetensors" && test -s "$out/cam/predictions.txt"
echo "trainers_ranks: the two-rank runs match the one-rank runs"
