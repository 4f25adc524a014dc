#!/usr/bin/env python3
"""Train RMTrack's network in PyTorch on exactly the stream `vkpose train rmtrack --export-samples FILE` wrote.

It answers one question: is a shortfall of the vkpose run (RMTrack's demo not learning rotation) in vkpose, or in
the task at that budget? The file holds every training step's network inputs (frame crops and renderings, float32
[B, 3, S, S] each) and labels (float32 [B, 6]: rotation vector, translation change / tz). The last tenth of the
steps is held out; the script reports the held-out MSE of the rotation and translation parts divided by the MSE of
predicting no change (1.0: nothing learned), per component too.

  --model vit      the demo architecture (models/rmtrack.h): three stride-2 convolutions (BatchNorm + ReLU after the
                   first two) to S/8 x S/8 tokens, class token, sinusoidal positions, pre-norm ViT, LayerNorm, FC
  --model cnn      a plain CNN (four conv-BN-ReLU pairs, each halving the side, then two FC layers), to tell the
                   architecture from the data
  --mask-dilate K  multiply the frame crop by the rendering's silhouette dilated K px (removes most background)

Adam with the vkpose run's schedule (linear warm-up over 100 steps, half a cosine to 1% of the lr). CPU only.
"""
import argparse
import math

import numpy as np
import torch
import torch.nn as nn


def sinusoidal(n, d):
    pos = torch.arange(n).float()[:, None]
    i = torch.arange(d // 2).float()[None]
    angle = pos / (10000 ** (2 * i / d))
    pe = torch.zeros(n, d)
    pe[:, 0::2], pe[:, 1::2] = torch.sin(angle), torch.cos(angle)
    return pe


class Vit(nn.Module):
    def __init__(self, size, stem=(32, 64), width=128, depth=2, heads=4):
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(6, stem[0], 3, 2, 1, bias=False), nn.BatchNorm2d(stem[0]), nn.ReLU(),
            nn.Conv2d(stem[0], stem[1], 3, 2, 1, bias=False), nn.BatchNorm2d(stem[1]), nn.ReLU(),
            nn.Conv2d(stem[1], width, 3, 2, 1))
        tokens = (size // 8) ** 2 + 1
        self.cls = nn.Parameter(torch.zeros(1, 1, width))
        self.register_buffer("pe", sinusoidal(tokens, width)[None])
        layer = nn.TransformerEncoderLayer(width, heads, 3 * width, 0.0, activation="gelu", batch_first=True,
                                           norm_first=True)
        self.encoder = nn.TransformerEncoder(layer, depth)
        self.norm = nn.LayerNorm(width)
        self.head = nn.Linear(width, 6)

    def forward(self, x):
        t = self.stem(x).flatten(2).transpose(1, 2)
        t = torch.cat([self.cls.expand(len(x), -1, -1), t], 1) + self.pe
        return self.head(self.norm(self.encoder(t))[:, 0])


class Cnn(nn.Module):
    def __init__(self, size):
        super().__init__()
        layers, c = [], 6
        for out in (32, 64, 128, 128):
            layers += [nn.Conv2d(c, out, 3, 1, 1, bias=False), nn.BatchNorm2d(out), nn.ReLU(),
                       nn.Conv2d(out, out, 3, 2, 1, bias=False), nn.BatchNorm2d(out), nn.ReLU()]
            c = out
        self.features = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(128 * (size // 16) ** 2, 256), nn.ReLU(), nn.Linear(256, 6))

    def forward(self, x):
        return self.head(self.features(x))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("samples", help="the file of --export-samples")
    p.add_argument("--batch", type=int, default=8, help="the vkpose run's --batch")
    p.add_argument("--size", type=int, default=64, help="the crop side S of the vkpose run's model")
    p.add_argument("--model", choices=["vit", "cnn"], default="vit")
    p.add_argument("--depth", type=int, default=2, help="ViT depth")
    p.add_argument("--epochs", type=int, default=1, help="passes over the training steps")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--translation-scale", type=float, default=10.0, help="RmtrackConfig::translation_output_scale")
    p.add_argument("--mask-dilate", type=int, default=-1)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)

    B, S = a.batch, a.size
    image = B * 3 * S * S
    per_step = 2 * image + B * 6
    raw = np.fromfile(a.samples, dtype="<f4")
    steps = raw.size // per_step
    if steps < 20 or raw.size % per_step:
        raise SystemExit(f"{a.samples}: {raw.size} floats is not a whole number (>= 20) of steps of batch {B} at "
                         f"{S}x{S} ({per_step} floats each); check --batch and --size")
    raw = raw.reshape(steps, per_step)
    crops = raw[:, :image].reshape(steps, B, 3, S, S).copy()
    renders = raw[:, image:2 * image].reshape(steps, B, 3, S, S)
    labels = raw[:, 2 * image:].reshape(steps, B, 6).copy()
    labels[..., 3:] *= a.translation_scale
    if a.mask_dilate >= 0:
        k = a.mask_dilate
        mask = torch.from_numpy((renders.max(2, keepdims=True) > 0).astype(np.float32)).reshape(-1, 1, S, S)
        crops *= nn.functional.max_pool2d(mask, 2 * k + 1, 1, k).reshape(steps, B, 1, S, S).numpy()
    x = torch.from_numpy(np.concatenate([crops, renders], 2))
    y = torch.from_numpy(labels)
    held = max(2, steps // 10)
    train = steps - held
    model = (Vit(S, depth=a.depth) if a.model == "vit" else Cnn(S))
    opt = torch.optim.Adam(model.parameters(), a.lr)
    total = a.epochs * train
    print(f"{a.samples}: {steps} steps of {B}, {train} for training ({a.epochs} epochs), {held} held out; "
          f"model {a.model}, lr {a.lr}" + (f", frame crop masked (dilation {a.mask_dilate} px)" if a.mask_dilate >= 0
                                           else ""))

    def lr_at(k):
        if k < 100:
            return a.lr * (k + 1) / 100
        return a.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * (k - 100) / max(1, total - 100))))

    def report(k):
        model.eval()
        with torch.no_grad():
            pred = torch.cat([model(x[train + i]) for i in range(held)])
        model.train()
        truth = y[train:].reshape(-1, 6)
        err, zero = ((pred - truth) ** 2).mean(0), (truth ** 2).mean(0)
        ratio = (err / zero).tolist()
        print(f"step {k:5d}: held-out MSE / no-change MSE: rotation {err[:3].sum() / zero[:3].sum():.3f}, "
              f"translation {err[3:].sum() / zero[3:].sum():.3f} (per component "
              + " ".join(f"{r:.3f}" for r in ratio) + ")", flush=True)

    k = 0
    for _ in range(a.epochs):
        for i in range(train):
            for group in opt.param_groups:
                group["lr"] = lr_at(k)
            loss = ((model(x[i]) - y[i]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            k += 1
            if k % 300 == 0:
                report(k)
    if k % 300:
        report(k)


if __name__ == "__main__":
    main()
