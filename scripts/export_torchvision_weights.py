#!/usr/bin/env python3
"""Convert torchvision resnet50 / vgg19 weights to a vkpose safetensors file (and optionally write an input batch).

vkpose's models use torchvision's parameter names (models/resnet50.h, models/vgg19.h), so the state dict is written
as is, every tensor as little-endian float32, with these exceptions:
  * BatchNorm's num_batches_tracked is dropped: vkpose does not keep it (it only matters for momentum=None).
  * The running statistics are kept under torchvision's names (<bn>.running_mean, <bn>.running_var).

Where the weights come from (exactly one):
  --pth FILE          a saved state dict (torch.save(model.state_dict(), FILE)) or a whole saved model
  --pretrained        torchvision's ImageNet weights (IMAGENET1K_V1; downloads them, needs internet)
  --random --seed S   a freshly built model, torchvision's initialization under torch.manual_seed(S)

Examples:
  export_torchvision_weights.py resnet50 --pretrained --output resnet50.safetensors
  export_torchvision_weights.py vgg19 --pth vgg19.pth --output vgg19.safetensors
  export_torchvision_weights.py resnet50 --random --seed 0 --output w.safetensors \\
      --batch-shape 2,3,64,64 --batch-seed 1 --batch-output x.safetensors

Then: vkpose run resnet50 --weights w.safetensors --input x.safetensors --output y.safetensors

The safetensors file is written by hand (8-byte little-endian header length, JSON header, raw data) so the script
needs only torch, torchvision and numpy; the module's read_safetensors() reads vkpose's output files back.
"""

import argparse
import json
import os
import struct
import sys

import numpy as np

MODELS = ("resnet50", "vgg19")

# numpy dtype <-> safetensors dtype names.
_TO_SAFETENSORS = {
    np.dtype("float32"): "F32",
    np.dtype("float64"): "F64",
    np.dtype("float16"): "F16",
    np.dtype("int64"): "I64",
    np.dtype("int32"): "I32",
    np.dtype("int16"): "I16",
    np.dtype("int8"): "I8",
    np.dtype("uint8"): "U8",
    np.dtype("bool"): "BOOL",
}
_FROM_SAFETENSORS = {v: k for k, v in _TO_SAFETENSORS.items()}


def write_safetensors(path, tensors, metadata=None):
    """Writes {name: numpy array} to `path` (via a temporary file renamed over it)."""
    header = {}
    offset = 0
    blobs = []
    for name in sorted(tensors):
        array = np.ascontiguousarray(tensors[name])
        if array.dtype not in _TO_SAFETENSORS:
            raise ValueError(f"{path}: tensor '{name}' has dtype {array.dtype}, which safetensors cannot hold")
        data = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
        header[name] = {
            "dtype": _TO_SAFETENSORS[array.dtype],
            "shape": list(array.shape),
            "data_offsets": [offset, offset + len(data)],
        }
        offset += len(data)
        blobs.append(data)
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    encoded = json.dumps(header, separators=(",", ":")).encode("utf-8")
    encoded += b" " * (-len(encoded) % 8)  # the format allows trailing spaces; keeps the data 8-byte aligned
    tmp = f"{path}.tmp.{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(encoded)))
        f.write(encoded)
        for data in blobs:
            f.write(data)
    os.replace(tmp, path)


def read_safetensors(path):
    """Returns ({name: numpy array}, metadata dict) of a safetensors file."""
    with open(path, "rb") as f:
        raw = f.read()
    if len(raw) < 8:
        raise ValueError(f"{path}: shorter than the 8-byte header length")
    (length,) = struct.unpack("<Q", raw[:8])
    if 8 + length > len(raw):
        raise ValueError(f"{path}: header length {length} runs past the end of the file ({len(raw)} bytes)")
    header = json.loads(raw[8 : 8 + length].decode("utf-8"))
    metadata = header.pop("__metadata__", {})
    data = memoryview(raw)[8 + length :]
    tensors = {}
    for name, info in header.items():
        dtype = _FROM_SAFETENSORS.get(info["dtype"])
        if dtype is None:
            raise ValueError(f"{path}: tensor '{name}' has dtype {info['dtype']}, which this reader does not know")
        begin, end = info["data_offsets"]
        array = np.frombuffer(data[begin:end], dtype=dtype.newbyteorder("<")).astype(dtype)
        tensors[name] = array.reshape(info["shape"])
    return tensors, metadata


def vkpose_state_dict(state_dict):
    """A torch state dict -> {name: float32 numpy array} with the names vkpose's loader expects."""
    import torch

    out = {}
    for name, tensor in state_dict.items():
        if name.endswith(".num_batches_tracked"):
            continue
        out[name] = tensor.detach().cpu().to(dtype=torch.float32).numpy().copy()
    return out


def build_model(model, seed, classifier_width=None, num_classes=1000):
    """torchvision's `model` with its own random initialization under torch.manual_seed(seed).

    classifier_width (vgg19 only) replaces fc6/fc7's 4096 outputs, initialized as torchvision's VGG does
    (N(0, 0.01) weights, zero bias): fc6's 25088 x 4096 weight (411 MB) is larger than a storage buffer binding
    may be on lavapipe (128 MiB), so tests there use a narrower classifier.
    """
    import torch
    import torchvision

    torch.manual_seed(seed)
    if model == "resnet50":
        if classifier_width is not None:
            raise ValueError("--classifier-width applies to vgg19 only")
        return torchvision.models.resnet50(weights=None, num_classes=num_classes)
    if model == "vgg19":
        net = torchvision.models.vgg19(weights=None, num_classes=num_classes)
        if classifier_width is not None:
            in_features = net.classifier[0].in_features
            net.classifier[0] = torch.nn.Linear(in_features, classifier_width)
            net.classifier[3] = torch.nn.Linear(classifier_width, classifier_width)
            net.classifier[6] = torch.nn.Linear(classifier_width, num_classes)
            for index in (0, 3, 6):
                torch.nn.init.normal_(net.classifier[index].weight, 0, 0.01)
                torch.nn.init.constant_(net.classifier[index].bias, 0)
        return net
    raise ValueError(f"unknown model '{model}' ({', '.join(MODELS)})")


def pretrained_model(model):
    import torchvision

    if model == "resnet50":
        return torchvision.models.resnet50(weights=torchvision.models.ResNet50_Weights.IMAGENET1K_V1)
    return torchvision.models.vgg19(weights=torchvision.models.VGG19_Weights.IMAGENET1K_V1)


def load_pth(path):
    import torch

    loaded = torch.load(path, map_location="cpu")
    if isinstance(loaded, torch.nn.Module):
        return loaded.state_dict()
    if isinstance(loaded, dict) and "state_dict" in loaded and isinstance(loaded["state_dict"], dict):
        loaded = loaded["state_dict"]
    if not isinstance(loaded, dict):
        raise ValueError(f"{path}: holds a {type(loaded).__name__}, not a state dict or a model")
    # Weights saved from nn.DataParallel carry a "module." prefix.
    if loaded and all(k.startswith("module.") for k in loaded):
        loaded = {k[len("module.") :]: v for k, v in loaded.items()}
    return loaded


def make_batch(shape, seed):
    """A float32 batch of N(0, 1) values, reproducible from `seed` (torch's generator)."""
    import torch

    generator = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=generator, dtype=torch.float32)


def parse_shape(text):
    try:
        shape = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of integers (e.g. 2,3,64,64)")
    if len(shape) != 4 or shape[1] != 3 or min(shape) < 1:
        raise argparse.ArgumentTypeError(f"batch shape {shape} must be N,3,H,W with positive sizes")
    return shape


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("model", choices=MODELS, help="the torchvision architecture")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--pth", metavar="FILE", help="a torch.save()d state dict or model")
    source.add_argument("--pretrained", action="store_true", help="torchvision's ImageNet weights (downloads)")
    source.add_argument("--random", action="store_true", help="torchvision's random initialization (see --seed)")
    parser.add_argument("--seed", type=int, default=0, help="torch.manual_seed for --random (default 0)")
    parser.add_argument("--num-classes", type=int, default=1000, help="classifier outputs for --random (default 1000)")
    parser.add_argument(
        "--classifier-width",
        type=int,
        help="vgg19 with --random: fc6/fc7 width instead of 4096 (lavapipe cannot bind fc6's 411 MB weight)",
    )
    parser.add_argument("--output", "-o", metavar="FILE", help="the weights file to write (safetensors)")
    parser.add_argument("--batch-shape", type=parse_shape, metavar="N,3,H,W", help="also write an N(0,1) input batch")
    parser.add_argument("--batch-seed", type=int, default=1, help="seed of the input batch (default 1)")
    parser.add_argument("--batch-output", metavar="FILE", help="where the batch goes (tensor 'input')")
    args = parser.parse_args(argv)

    has_source = args.pth or args.pretrained or args.random
    if not has_source and not args.batch_shape:
        parser.error("nothing to do: give a weight source (--pth, --pretrained or --random) and --output, "
                     "and/or --batch-shape with --batch-output")
    if has_source and not args.output:
        parser.error("--output is required with --pth, --pretrained or --random")
    if args.output and not has_source:
        parser.error("--output needs a weight source: --pth FILE, --pretrained or --random")
    if bool(args.batch_shape) != bool(args.batch_output):
        parser.error("--batch-shape and --batch-output go together")
    if args.classifier_width is not None and not (args.random and args.model == "vgg19"):
        parser.error("--classifier-width applies to vgg19 with --random only")

    if has_source:
        if args.pth:
            state, origin = load_pth(args.pth), args.pth
        elif args.pretrained:
            state, origin = pretrained_model(args.model).state_dict(), "torchvision IMAGENET1K_V1"
        else:
            model = build_model(args.model, args.seed, args.classifier_width, args.num_classes)
            state, origin = model.state_dict(), f"torchvision random init, torch.manual_seed({args.seed})"
        tensors = vkpose_state_dict(state)
        write_safetensors(args.output, tensors, {"model": args.model, "source": origin})
        count = sum(t.size for t in tensors.values())
        print(f"wrote {len(tensors)} tensors ({count} values) of {args.model} ({origin}) to {args.output}")
    if args.batch_shape:
        batch = make_batch(args.batch_shape, args.batch_seed).numpy()
        write_safetensors(args.batch_output, {"input": batch}, {"seed": args.batch_seed})
        print(f"wrote input batch {list(batch.shape)} (seed {args.batch_seed}) to {args.batch_output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
