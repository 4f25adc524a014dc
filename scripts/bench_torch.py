#!/usr/bin/env python3
"""PyTorch side of `vkpose bench resnet50`: torchvision's resnet50 timed on the CPU, the same work as vkpose's.

  forward_ms     eval mode, torch.no_grad(), batch --batch at --size x --size
  step_ms        train mode: forward, MSE loss against a fixed random target over the logits, backward, Adam step
                 (lr 1e-4), zero_grad(set_to_none=True)
  forward_b1_ms  as forward_ms at batch 1

Medians over --repeats runs after --warmup runs each (oneDNN needs several calls to reach its speed). Prints one JSON object as its last line, with the torch
version, threads and the BLAS library loaded (Debian's torch uses the reference BLAS unless libopenblas0-pthread
is installed; convolutions go through oneDNN either way). Exit status 2 when torch cannot be imported.

Example: bench_torch.py resnet50 --batch 4 --repeats 3
"""
import argparse
import json
import statistics
import sys
import time


def median_ms(repeats, warmup, fn):
    # Warm-up: oneDNN creates and caches its primitives and weight layouts over the first few calls; measured here,
    # the first 3 to 5 batch-4 forwards take 1.3-3 s and later ones about 0.2 s.
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def loaded_blas():
    try:
        with open("/proc/self/maps") as f:
            libs = {line.split()[-1] for line in f if "blas" in line.lower() and "/" in line}
    except OSError:
        return "unknown"
    return ", ".join(sorted(libs)) or "none loaded"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", choices=["resnet50"])
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--size", type=int, default=224, help="input height and width")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=5, help="untimed runs before the timed ones (default 5)")
    parser.add_argument("--threads", type=int, default=2, help="torch.set_num_threads (default 2)")
    parser.add_argument("--no-batch1", action="store_true", help="skip the batch-1 forward")
    args = parser.parse_args()
    try:
        import torch
        import torchvision
    except Exception as e:  # any import failure means "no PyTorch here"
        print(json.dumps({"error": f"import torch failed: {e}"}))
        return 2
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    model = torchvision.models.resnet50(weights=None)
    x = torch.randn(args.batch, 3, args.size, args.size)
    target = torch.randn(args.batch, 1000)
    result = {"torch": torch.__version__, "threads": torch.get_num_threads(), "batch": args.batch, "size": args.size,
              "repeats": args.repeats, "warmup": args.warmup}

    model.eval()

    def forward(batch):
        with torch.no_grad():
            model(batch)

    print(f"torch: forward, batch {args.batch}", file=sys.stderr, flush=True)
    result["forward_ms"] = median_ms(args.repeats, args.warmup, lambda: forward(x))
    if not args.no_batch1:
        print("torch: forward, batch 1", file=sys.stderr, flush=True)
        result["forward_b1_ms"] = median_ms(args.repeats, args.warmup, lambda: forward(x[:1].contiguous()))

    model.train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)

    def step():
        loss = torch.nn.functional.mse_loss(model(x), target)
        loss.backward()
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)

    print(f"torch: training step, batch {args.batch}", file=sys.stderr, flush=True)
    result["step_ms"] = median_ms(args.repeats, args.warmup, step)
    result["blas"] = loaded_blas()
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
