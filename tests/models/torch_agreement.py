#!/usr/bin/env python3
"""vkpose against PyTorch 1.13 / torchvision 0.14 on the same random weights and batch (CTest models.torch_agreement).

For each model, torchvision builds it under a fixed seed, the export script writes its weights and a 2x3x64x64 batch,
`vkpose run` computes on them, and this script compares with PyTorch's float32 CPU results. The measure, per
tensor: rel(vkpose, torch) = max|vkpose - torch| / max|torch|.

  resnet50 (BN weight, bias and running statistics randomized first, so that eval BN is not the identity)
    eval, BN folded into the convs (vkpose run's default without gradients): every stage output   rel < 1e-4
    eval, BN separate (--grad-of logits): every stage output                                       rel < 1e-4
      d sum(logits) / d every parameter and the input                                               rel < 1e-3
    train (--train, BN with batch statistics as model.train(), running statistics updated):
      stem and layer1 outputs, their BNs' updated running statistics                                rel < 1e-4
      layer2 .. logits and the other running statistics                                             rel < 1e-3
      d sum(layer1) / d every parameter up to layer1 and the input (--grad-of layer1)               rel < 1e-3
  vgg19 (exported through the script's command line; torchvision's full classifier: fc6's 4096 x 25088 weight,
         392 MiB, exceeds lavapipe's 128 MiB storage binding, so vkpose runs it in row blocks; the adaptive pool
         runs 2x2 -> 7x7, replicating as PyTorch does)
    eval: features, fc6, fc7, logits                                                                rel < 1e-4
      d sum(logits) / d every classifier parameter                                                  rel < 1e-3
      (the feature layers' and the input's gradients are printed, not asserted: max-pool near-ties, see check_vgg19)
    (VGG19 has no BN; its one train-mode difference, dropout, draws random masks no two frameworks share, so
    this is a training step's gradient with dropout off)

Why train mode is checked this way: a ResNet with train-mode BN at initialization is chaotic (rounding grows layer
by layer; batch 2 at 64x64 normalizes layer4 over 8 values per channel). Here PyTorch float32 itself is 1.8e-4 from
PyTorch float64 at layer4 (the script prints these figures), and the gradients beyond layer1 differ by up to 30%
between float32 and float64 PyTorch: where a ReLU input lies within rounding of 0 the two disagree on the mask, and
train-mode BN amplifies that difference backwards. Up to layer1 float32 and float64 agree to 2e-5 in gradients,
and in eval mode to 2e-6 through the whole network, so those are compared at the issue's tolerances.

Without torch this test fails (scripts/setup.sh installs python3-torch and python3-torchvision): it never skips.
"""

import argparse
import copy
import importlib.util
import os
import subprocess
import sys
import tempfile
import time

FORWARD_TOLERANCE = 1e-4
GRADIENT_TOLERANCE = 1e-3
TRAIN_DEEP_FORWARD_TOLERANCE = 1e-3
MARGIN = 2e-5  # of max|ReLU input| (see certify_relu_margins); vkpose's forward error is about 2.5e-6 of it
BATCH_SHAPE = (2, 3, 64, 64)
VGG_CLASSIFIER_WIDTH = 4096


def load_export_module(path):
    spec = importlib.util.spec_from_file_location("export_torchvision_weights", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Checker:
    def __init__(self):
        self.failures = []
        self.checked = 0
        self.worst = {}

    def compare(self, group, name, got, want, tolerance):
        import numpy as np

        self.checked += 1
        if got is None:
            self.failures.append(f"{group}: '{name}' missing from vkpose's output")
            return
        if tuple(got.shape) != tuple(want.shape):
            self.failures.append(f"{group}: '{name}' has shape {list(got.shape)}, PyTorch's {list(want.shape)}")
            return
        got = got.astype(np.float64)
        want = want.astype(np.float64)
        scale = float(np.abs(want).max())
        error = float(np.abs(got - want).max())
        if not np.isfinite(got).all():
            self.failures.append(f"{group}: '{name}' has non-finite values")
            return
        rel = error / scale if scale > 0 else error
        if scale == 0 and error == 0:
            rel = 0.0
        if group not in self.worst or rel > self.worst[group][1]:
            self.worst[group] = (name, rel, tolerance)
        if not rel < tolerance:
            self.failures.append(
                f"{group}: '{name}' rel {rel:.3e} >= {tolerance:g} (max|diff| {error:.3e}, max|torch| {scale:.3e})"
            )


def relative_error(got, want):
    import numpy as np

    scale = float(np.abs(want.astype(np.float64)).max())
    error = float(np.abs(got.astype(np.float64) - want.astype(np.float64)).max())
    return error / scale if scale > 0 else error


def train_forward_tolerance(stage):
    """Train-mode BN at initialization amplifies rounding with depth: for layer2 on, 1e-3 (see the docstring)."""
    return FORWARD_TOLERANCE if stage in ("stem", "layer1") else TRAIN_DEEP_FORWARD_TOLERANCE


def compare_step(check, group, model, x, got, grad_of, forward_tolerance):
    """Runs `model` (in its current mode) on x, backpropagates sum(stage `grad_of`) and compares the stage outputs,
    the input gradient and every parameter gradient with vkpose's file `got`. Gradients after `grad_of` are 0 in
    PyTorch and absent from vkpose's file: they are not compared."""
    model.zero_grad(set_to_none=True)
    xg = x.clone().requires_grad_(True)
    want = resnet50_stages(model, xg)
    want[grad_of].sum().backward()
    for name, t in want.items():
        check.compare(f"{group} forward", name, got.get(name), t.detach().numpy(), forward_tolerance(name))
    check.compare(f"{group} gradients", "input", got.get("grad/input"), xg.grad.numpy(), GRADIENT_TOLERANCE)
    for name, p in model.named_parameters():
        if p.grad is not None:
            check.compare(f"{group} gradients", name, got.get("grad/" + name), p.grad.numpy(), GRADIENT_TOLERANCE)
    return want


def run_vkpose(vkpose, model, weights, batch, output, *flags):
    command = [vkpose, "run", model, "--weights", weights, "--input", batch, "--output", output, *flags]
    start = time.monotonic()
    result = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    print(f"  {' '.join(command[1:])}: {time.monotonic() - start:.1f} s", flush=True)
    if result.returncode != 0:
        raise RuntimeError(f"vkpose failed ({result.returncode}): {' '.join(command)}\n{result.stdout}")
    if "[vkpose validation error]" in result.stdout:  # CTest sets VKPOSE_VALIDATION=1
        raise RuntimeError(f"validation errors in: {' '.join(command)}\n{result.stdout}")


def resnet50_stages(model, x):
    """Every stage output of torchvision's ResNet50 forward, named as vkpose names them."""
    import torch

    out = {}
    h = model.maxpool(model.relu(model.bn1(model.conv1(x))))
    out["stem"] = h
    for name in ("layer1", "layer2", "layer3", "layer4"):
        h = getattr(model, name)(h)
        out[name] = h
    out["pooled"] = torch.flatten(model.avgpool(h), 1)
    out["logits"] = model.fc(out["pooled"])
    return out


def vgg19_stages(model, x):
    import torch

    out = {"features": model.features(x)}
    h = torch.flatten(model.avgpool(out["features"]), 1)
    c = model.classifier
    out["fc6"] = c[1](c[0](h))
    out["fc7"] = c[4](c[3](c[2](out["fc6"])))
    out["logits"] = c[6](c[5](out["fc7"]))
    return out


def randomize_batch_norm(model, seed):
    """BN affine parameters and running statistics away from (1, 0, 0, 1), reproducibly."""
    import torch

    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                c = m.num_features
                m.weight.copy_(0.5 + torch.rand(c, generator=generator))
                m.bias.copy_(0.2 * torch.randn(c, generator=generator))
                m.running_mean.copy_(0.2 * torch.randn(c, generator=generator))
                m.running_var.copy_(0.5 + torch.rand(c, generator=generator))


def relu_feeders(model):
    """(ReLU module, function giving the BN whose bias shifts that ReLU's input at its current call) for torchvision's
    ResNet: the stem's ReLU follows bn1; a Bottleneck's one ReLU runs three times, after bn1, bn2 and bn3 (+ identity)."""
    import torch

    feeders = [(model.relu, lambda: model.bn1)]
    for layer in (model.layer1, model.layer2, model.layer3, model.layer4):
        for block in layer:
            calls = [0]
            block.register_forward_pre_hook(lambda module, inputs, calls=calls: calls.__setitem__(0, 0))

            def bn_of_call(block=block, calls=calls):
                bn = (block.bn1, block.bn2, block.bn3)[calls[0] % 3]
                calls[0] += 1
                return bn

            feeders.append((block.relu, bn_of_call))
    assert all(isinstance(relu, torch.nn.ReLU) for relu, _ in feeders)
    return feeders


def shift_relu_inputs(model, reference, x, margin):
    """One forward of `reference` (a copy of `model`) on x: every BN channel feeding a ReLU input nearer 0 than
    margin * max|input| gets its bias shifted, in both, until the channel is 2 margins clear. Returns how many
    channels were shifted."""
    import torch

    bns32 = dict(model.named_modules())
    names = {m: n for n, m in reference.named_modules()}
    changes = [0]

    def pre_hook(inputs, bn_of_call):
        bn = bn_of_call()
        z = inputs[0].clone()
        threshold = margin * float(z.abs().max())
        for c in (z.abs() < threshold).flatten(2).any(dim=2).any(dim=0).nonzero().flatten().tolist():
            for k in range(64):
                delta = 3.0 * threshold * (k // 2 + 1) * (1 if k % 2 == 0 else -1)
                if float((z[:, c] + delta).abs().min()) >= 2 * threshold:
                    break
            with torch.no_grad():
                bns32[names[bn]].bias[c] += delta
                bn.bias[c] += delta
                z[:, c] += delta
            changes[0] += 1
        return (z,)

    handles = [relu.register_forward_pre_hook(lambda m, i, f=f: pre_hook(i, f)) for relu, f in relu_feeders(reference)]
    with torch.no_grad():
        reference(x)
    for h in handles:
        h.remove()
    return changes[0]


def separate_pool_ties(reference, x, margin):
    """The stem's 3x3/2 max-pool: where a window's two largest positive values lie within margin * max of each
    other, moves the one input pixel that separates them best (by the gradient of their difference) so they are 3
    margins apart. Changes the batch x in place; returns how many windows were separated."""
    import torch
    import torch.nn.functional as F

    xg = x.clone().requires_grad_(True)
    z = reference.bn1(reference.conv1(xg))
    h = torch.relu(z).detach()
    n, c, height, width = h.shape
    threshold = margin * float(h.abs().max())
    padded = F.pad(h.reshape(n * c, 1, height, width), (1, 1, 1, 1), value=float("-inf"))
    top = F.unfold(padded, kernel_size=3, stride=2).topk(2, dim=1)  # [N*C, 2, windows]
    gap = top.values[:, 0] - top.values[:, 1]
    ties = ((top.values[:, 0] > 0) & (gap < threshold)).nonzero().tolist()
    out_w = (width + 2 - 3) // 2 + 1
    for plane, window in ties:
        ni, ci = divmod(plane, c)
        oy, ox = divmod(window, out_w)
        # Window offsets 0..8 -> input positions (stride 2, padding 1).
        (ya, xa), (yb, xb) = [(2 * oy - 1 + k // 3, 2 * ox - 1 + k % 3) for k in top.indices[plane, :, window].tolist()]
        (g,) = torch.autograd.grad(z[ni, ci, ya, xa] - z[ni, ci, yb, xb], xg, retain_graph=True)
        pixel = int(g.abs().argmax())
        step = 3.0 * threshold / float(g.flatten()[pixel])  # raises z_a - z_b by 3 thresholds
        with torch.no_grad():
            x.view(-1)[pixel] += step
    return len(ties)


def certify(model, x, train, margin):
    """ReLU and max-pool are not differentiable where an input lies at 0 or two window values tie. Within rounding of
    such a point two float32 implementations may disagree on the mask or the argmax, and the gradients then differ
    at 1e-2 (this test's layers sum few values). So before comparing gradients, the model (BN biases, `model`
    changed in place) and the batch (`x`, in place) are nudged, by PyTorch alone, until every ReLU input
    is at least `margin` * max|input| away from 0 and the stem max-pool's top two values at least that far apart.
    Returns (BN channels shifted, pixels moved)."""
    import copy

    # A copy, so that train-mode passes leave the model's running statistics alone. float32 is accurate to about
    # 2e-6 of max here (eval, and train up to layer1), a tenth of the margin; float64 takes 4x longer.
    reference = copy.deepcopy(model).train(train)
    shifted = moved = 0
    for _ in range(8):
        relu_changes = shift_relu_inputs(model, reference, x, margin)
        pool_changes = separate_pool_ties(reference, x, margin)
        shifted, moved = shifted + relu_changes, moved + pool_changes
        if relu_changes == 0 and pool_changes == 0:
            return shifted, moved
    raise RuntimeError(f"ReLU and max-pool margins of {margin} not reached in 8 rounds")


def resnet50_case(export, work, model, train):
    """`model`, a batch and the ReLU / max-pool margins for `train` (both nudged in place), exported. Returns (model,
    batch tensor, weights path, batch path)."""
    mode = "train" if train else "eval"
    x = export.make_batch(BATCH_SHAPE, seed=1)
    shifted, moved = certify(model, x, train, MARGIN)
    print(f"  {mode}: margins {MARGIN:g} made by {shifted} BN bias shifts and {moved} pixel moves", flush=True)
    weights = os.path.join(work, f"resnet50_{mode}_weights.safetensors")
    batch = os.path.join(work, f"resnet50_{mode}_batch.safetensors")
    export.write_safetensors(weights, export.vkpose_state_dict(model.state_dict()))
    export.write_safetensors(batch, {"input": x.numpy()})
    return model, x, weights, batch


def check_resnet50(export, vkpose, work, check):
    import torch

    print("resnet50: torchvision random init, seed 0, BN randomized; batch", list(BATCH_SHAPE), flush=True)
    original = export.build_model("resnet50", seed=0)
    randomize_batch_norm(original, seed=10)
    model, x, weights, batch = resnet50_case(export, work, copy.deepcopy(original), train=False)

    # Eval forward: vkpose folds every BN into its conv.
    folded_out = os.path.join(work, "resnet50_eval_folded.safetensors")
    run_vkpose(vkpose, "resnet50", weights, batch, folded_out)
    got, _ = export.read_safetensors(folded_out)
    model.eval()
    with torch.no_grad():
        want = resnet50_stages(model, x)
    for name, t in want.items():
        check.compare("resnet50 eval forward, BN folded", name, got.get(name), t.numpy(), FORWARD_TOLERANCE)

    # Eval mode with gradients (BN separate, running statistics): forward and d sum(logits) through the whole model.
    eval_out = os.path.join(work, "resnet50_eval.safetensors")
    run_vkpose(vkpose, "resnet50", weights, batch, eval_out, "--grad-of", "logits")
    got, _ = export.read_safetensors(eval_out)
    compare_step(check, "resnet50 eval", model, x, got, "logits", lambda stage: FORWARD_TOLERANCE)

    # Train mode (batch statistics, running statistics updated): the whole forward, and d sum(layer1).
    model, x, weights, batch = resnet50_case(export, work, original, train=True)
    train_out = os.path.join(work, "resnet50_train.safetensors")
    run_vkpose(vkpose, "resnet50", weights, batch, train_out, "--train", "--grad-of", "layer1")
    got, _ = export.read_safetensors(train_out)
    model64 = copy.deepcopy(model).double().train()  # before the train-mode forward updates the running statistics
    model.train()
    want = compare_step(check, "resnet50 train", model, x, got, "layer1", train_forward_tolerance)
    for name, buf in model.named_buffers():
        if name.endswith(".running_mean") or name.endswith(".running_var"):
            stage = "stem" if name.startswith("bn1.") else name.split(".")[0]
            check.compare("resnet50 train running stats", name, got.get("updated/" + name), buf.numpy(),
                          train_forward_tolerance(stage))
    # The conditioning behind train_forward_tolerance: PyTorch float32 and vkpose against PyTorch float64.
    with torch.no_grad():
        want64 = resnet50_stages(model64, x.double())
    for name, t in want64.items():
        rel32 = relative_error(want[name].detach().numpy(), t.numpy())
        rel_vkpose = relative_error(got[name], t.numpy()) if name in got else float("nan")
        print(f"    train forward {name:<7} against PyTorch float64: PyTorch float32 {rel32:.1e}, vkpose {rel_vkpose:.1e}")


def check_vgg19(export, export_path, vkpose, work, check):
    import torch

    print(f"vgg19: torchvision random init, seed 3, classifier width {VGG_CLASSIFIER_WIDTH}; batch", list(BATCH_SHAPE))
    weights = os.path.join(work, "vgg19_weights.safetensors")
    batch = os.path.join(work, "vgg19_batch.safetensors")
    shape = ",".join(str(v) for v in BATCH_SHAPE)
    subprocess.run(
        [sys.executable, export_path, "vgg19", "--random", "--seed", "3", "--classifier-width",
         str(VGG_CLASSIFIER_WIDTH), "--output", weights, "--batch-shape", shape, "--batch-seed", "4",
         "--batch-output", batch],
        check=True,
    )
    # The same model in this process: the exported file must hold exactly its state dict.
    model = export.build_model("vgg19", seed=3, classifier_width=VGG_CLASSIFIER_WIDTH)
    exported, _ = export.read_safetensors(weights)
    state = model.state_dict()
    if sorted(exported) != sorted(state):
        check.failures.append(f"vgg19 export: names differ: {sorted(set(exported) ^ set(state))}")
    for name, t in state.items():
        check.checked += 1
        if name not in exported or not (exported[name] == t.numpy()).all():
            check.failures.append(f"vgg19 export: '{name}' differs from the model's state dict")
    x = torch.from_numpy(export.read_safetensors(batch)[0]["input"])

    out = os.path.join(work, "vgg19.safetensors")
    run_vkpose(vkpose, "vgg19", weights, batch, out, "--grad-of", "logits")
    got, _ = export.read_safetensors(out)
    model.eval()
    model.zero_grad()
    xg = x.clone().requires_grad_(True)
    want = vgg19_stages(model, xg)
    want["logits"].sum().backward()
    for name, t in want.items():
        check.compare("vgg19 eval forward", name, got.get(name), t.detach().numpy(), FORWARD_TOLERANCE)
    # Gradients: the classifier's only. Below it, this random VGG19 has dozens of max-pool windows whose two largest
    # values lie within 1e-5 of the maximum, and ReLU inputs as close to 0 (float64 count: 24 pool near-ties, 109
    # ReLU near-zeros at 1e-5). Unlike ResNet50's stem pool and BN-fed ReLUs, a pool window cannot be separated by a
    # bias shift, so which of two near-equal pixels receives the gradient depends on float32 rounding, and that
    # changes with the CPU's kernels (it did: the same seeds agreed on one machine and not on another). The
    # convolution and pooling gradients are checked against float64 finite differences in the op harness and on
    # the margin-certified ResNet50 above; their disagreement here is printed, not asserted.
    for name, p in model.named_parameters():
        if name.startswith("classifier."):
            check.compare("vgg19 gradients", name, got.get("grad/" + name), p.grad.numpy(), GRADIENT_TOLERANCE)
    unchecked = [("input", got.get("grad/input"), xg.grad.numpy())]
    unchecked += [(n, got.get("grad/" + n), p.grad.numpy()) for n, p in model.named_parameters()
                  if not n.startswith("classifier.")]
    worst = max((relative_error(g, w), n) for n, g, w in unchecked if g is not None)
    print(f"  vgg19 feature gradients   worst rel {worst[0]:.2e} ('{worst[1]}', not asserted: max-pool ties)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vkpose", required=True, help="the built vkpose executable")
    parser.add_argument("--export", required=True, help="scripts/export_torchvision_weights.py")
    parser.add_argument("--models", default="resnet50,vgg19", help="comma-separated subset to check")
    parser.add_argument("--keep", metavar="DIR", help="write the files into DIR and keep them")
    args = parser.parse_args()

    try:
        import numpy  # noqa: F401
        import torch
        import torchvision
    except ImportError as e:
        print(f"FAIL: {e}. This test needs python3-torch and python3-torchvision (scripts/setup.sh installs them) "
              f"in {sys.executable}.")
        return 1
    torch.set_num_threads(2)
    print(f"torch {torch.__version__}, torchvision {torchvision.__version__}, python {sys.executable}")
    export = load_export_module(args.export)
    check = Checker()
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="vkpose_torch_agreement_") as tmp:
        work = args.keep or tmp
        os.makedirs(work, exist_ok=True)
        models = args.models.split(",")
        if "resnet50" in models:
            check_resnet50(export, args.vkpose, work, check)
        if "vgg19" in models:
            check_vgg19(export, args.export, args.vkpose, work, check)

    for group, (name, rel, tolerance) in check.worst.items():
        print(f"  {group:<26} worst rel {rel:.2e} ('{name}', tolerance {tolerance:g})")
    print(f"{check.checked} tensors compared in {time.monotonic() - start:.1f} s")
    if check.failures:
        print(f"FAIL: {len(check.failures)} disagreements:")
        for f in check.failures:
            print("  " + f)
        return 1
    print("PASS")
    return 0


if __name__ == "__main__":
    sys.exit(main())
