#!/usr/bin/env python3
"""The step time of data-parallel training at N ranks, on paper: compute time + the all-reduce of the gradients
that overlap with the backward pass does not hide.

Ring all-reduce of S bytes over N ranks on links of B bytes/s, in k buckets, each message paying a latency a:
    T_comm = 2 (N - 1) / N * S / B + 2 (N - 1) * k * a
With overlap, the buckets are reduced while the backward pass (taken as 2/3 of the compute) goes on; what stays
exposed is the part of T_comm longer than the backward pass, and at least the last bucket's own all-reduce:
    T_exposed = max(T_comm - T_backward, T_comm / k)
Without overlap the whole T_comm is exposed. Weak scaling: every rank keeps its per-rank batch.

    python3 scripts/ddp_scaling.py                          # the table of docs/distributed.md
    python3 scripts/ddp_scaling.py --model rmtrack:21.55e6:25 --ranks 8,64 --links 100
"""
import argparse
import math

# name: (parameters, compute ms of one training step per rank). The compute times are assumptions, not
# measurements: the training FLOPs of one step at batch 32 per rank (3x the forward's) at 33 TFLOP/s, half an
# H100's float32 peak without tensor cores (vkpose uses no cooperative matrices yet). ResNet50 4.1 GFLOP and VGG19
# 19.6 GFLOP per 224x224 image forward; RMTrack's paper model (ViT 14 blocks x 384 on 196 tokens, 21.55 M
# parameters as `vkpose bench ddp --model paper` counts them) about 8.6 GFLOP per 112x112 pair.
DEFAULT_MODELS = [
    ("resnet50", 25.557e6, 3 * 4.1e9 * 32 / 33e12 * 1e3),
    ("vgg19", 143.667e6, 3 * 19.6e9 * 32 / 33e12 * 1e3),
    ("rmtrack-paper", 21.55e6, 3 * 8.6e9 * 32 / 33e12 * 1e3),
]


def step_ms(params, compute_ms, ranks, link_gbit, bucket_mb, latency_us, overlap):
    size = params * 4
    if ranks == 1:
        return compute_ms, 0.0
    buckets = max(1, math.ceil(size / (bucket_mb * 2**20)))
    bandwidth = link_gbit * 1e9 / 8
    comm = (2 * (ranks - 1) / ranks * size / bandwidth + 2 * (ranks - 1) * buckets * latency_us * 1e-6) * 1e3
    if not overlap:
        return compute_ms + comm, comm
    exposed = max(comm - compute_ms * 2 / 3, comm / buckets)
    return compute_ms + exposed, exposed


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", action="append", default=[], help="NAME:PARAMETERS:COMPUTE_MS (repeatable)")
    parser.add_argument("--ranks", default="8,64,512")
    parser.add_argument("--links", default="25,100,400", help="link speeds in Gb/s")
    parser.add_argument("--bucket-mb", type=float, default=25)
    parser.add_argument("--latency-us", type=float, default=10, help="per message and hop")
    args = parser.parse_args()
    models = DEFAULT_MODELS
    if args.model:
        models = []
        for m in args.model:
            name, params, ms = m.split(":")
            models.append((name, float(params), float(ms)))
    ranks = [int(r) for r in args.ranks.split(",")]
    links = [float(l) for l in args.links.split(",")]
    print("| model | gradients | compute | link | " + " | ".join(f"N = {n}: overlap / none" for n in ranks) + " |")
    print("|---|---|---|---|" + "---|" * len(ranks))
    for name, params, compute in models:
        for link in links:
            cells = []
            for n in ranks:
                with_overlap, exposed = step_ms(params, compute, n, link, args.bucket_mb, args.latency_us, True)
                without, _ = step_ms(params, compute, n, link, args.bucket_mb, args.latency_us, False)
                cells.append(f"{with_overlap:.0f} / {without:.0f} ms ({100 * compute / with_overlap:.0f}%)")
            print(f"| {name} | {params * 4 / 2**20:.0f} MiB | {compute:.0f} ms | {link:g} Gb/s | " + " | ".join(cells)
                  + " |")
    print()
    print(f"(step time with overlap / without; in brackets the scaling efficiency with overlap, compute / step. "
          f"Buckets of {args.bucket_mb:g} MiB, {args.latency_us:g} us per message and hop.)")


if __name__ == "__main__":
    main()
