#!/usr/bin/env python3
"""PyTorch side of `vkpose bench vit` and `vkpose bench rmtrack`: the same ViT encoder (pre-norm
nn.TransformerEncoderLayer blocks, GELU, no dropout, final LayerNorm, a linear head on the class token, MSE loss,
Adam) timed on the CPU. With --stem C1,C2 --image S (bench rmtrack) RMTrack's convolution stem comes first: the
[B, 6, S, S] input through conv 3x3/2 + BatchNorm + ReLU to C1 and C2 channels, then conv 3x3/2 with bias to the
width, flattened to (S/8)^2 tokens (models/rmtrack.h).

Prints one JSON object: forward_ms and step_ms (medians after a warm-up), the torch version and its BLAS.
Exit status 2 when torch cannot be imported (the caller then skips the comparison)."""
import argparse
import json
import math
import statistics
import sys
import time


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--tokens", type=int, default=196)
    p.add_argument("--depth", type=int, default=14)
    p.add_argument("--width", type=int, default=384)
    p.add_argument("--mlp", type=int, default=1152)
    p.add_argument("--heads", type=int, default=6)
    p.add_argument("--outputs", type=int, default=6)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--stem", default="", help="C1,C2: RMTrack's convolution stem in front (needs --image)")
    p.add_argument("--image", type=int, default=112)
    a = p.parse_args()
    try:
        import torch
        from torch import nn
    except Exception as e:  # noqa: BLE001 - any import failure means "no PyTorch here"
        print(json.dumps({"error": f"import torch failed: {e}"}))
        return 2
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)

    class Vit(nn.Module):
        def __init__(self):
            super().__init__()
            self.cls_token = nn.Parameter(torch.randn(1, 1, a.width) * 0.02)
            self.blocks = nn.ModuleList(
                nn.TransformerEncoderLayer(a.width, a.heads, a.mlp, dropout=0.0, activation="gelu",
                                           batch_first=True, norm_first=True) for _ in range(a.depth))
            self.norm = nn.LayerNorm(a.width)
            self.head = nn.Linear(a.width, a.outputs)
            pos = torch.arange(a.tokens + 1, dtype=torch.float64)[:, None]
            j = torch.arange(a.width)
            angle = pos / torch.pow(10000.0, (2 * (j // 2)).double() / a.width)
            pe = torch.where(j % 2 == 0, torch.sin(angle), torch.cos(angle)).float()
            self.register_buffer("pos_embed", pe[None])
            self.stem = None
            if a.stem:
                c1, c2 = (int(c) for c in a.stem.split(","))
                self.stem = nn.Sequential(
                    nn.Conv2d(6, c1, 3, 2, 1, bias=False), nn.BatchNorm2d(c1), nn.ReLU(),
                    nn.Conv2d(c1, c2, 3, 2, 1, bias=False), nn.BatchNorm2d(c2), nn.ReLU(),
                    nn.Conv2d(c2, a.width, 3, 2, 1))

        def forward(self, x):
            if self.stem is not None:
                x = self.stem(x).flatten(2).transpose(1, 2)
            x = torch.cat([self.cls_token.expand(x.shape[0], -1, -1), x], dim=1) + self.pos_embed
            for block in self.blocks:
                x = block(x)
            return self.head(self.norm(x)[:, 0])

    if a.stem:
        a.tokens = (a.image // 8) ** 2
    model = Vit()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    x = torch.rand(a.batch, 6, a.image, a.image) if a.stem else torch.rand(a.batch, a.tokens, a.width) * 2 - 1
    target = torch.rand(a.batch, a.outputs) * 2 - 1

    def median_ms(fn):
        fn()  # warm-up
        times = []
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) * 1e3)
        return statistics.median(times)

    def forward():
        model.eval()
        with torch.no_grad():
            model(x)

    def step():
        model.train()
        opt.zero_grad(set_to_none=True)
        loss = nn.functional.mse_loss(model(x), target)
        loss.backward()
        opt.step()
        if not math.isfinite(loss.item()):
            raise RuntimeError("loss is not finite")

    result = {"forward_ms": median_ms(forward), "step_ms": median_ms(step), "torch": torch.__version__,
              "threads": torch.get_num_threads()}
    config = torch.__config__.show()
    result["blas"] = next((line.strip() for line in config.splitlines() if "BLAS_INFO" in line), "unknown")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
