#!/usr/bin/env python3
"""How far does a pose change move an object's visible surface in RMTrack's crop, in crop pixels?

It answers how much image signal each part of a perturbation leaves for the network to see. The model (a BOP PLY
in mm) is put at `--depth-mm` in `--orientations` random orientations (uniform over SO(3)). Points are sampled
uniformly by area on its triangles that face the camera (self-occlusion is ignored). The crop is the one the
trainer takes: side = `--crop-scale` x the projected diameter, resampled to `--crop-px` pixels. For each change,
the mean image displacement of those points is reported. "Less a shift" subtracts the best single 2D shift first
(the per-orientation mean displacement). That shift is what a translation could explain, so what remains is the
signal that tells a rotation from a translation.

  scripts/pose_signal.py DATASET/models/obj_000006.ply [--crop-px 64 --crop-scale 1.4 --depth-mm 700 --focal-px 286]
"""
import argparse
import json
import os

import numpy as np


def read_ply(path):
    """Vertices (N, 3) and triangles (M, 3) of a binary little-endian or ascii PLY as vkpose writes them."""
    with open(path, "rb") as f:
        header = []
        while True:
            line = f.readline()
            if not line:
                raise SystemExit(f"{path}: no end_header")
            header.append(line.decode("ascii", "replace").strip())
            if header[-1] == "end_header":
                break
        fmt = header[1].split()[1]
        if fmt not in ("binary_little_endian", "ascii"):
            raise SystemExit(f"{path}: PLY format {fmt} is not supported")
        sizes = {"float": "<f4", "double": "<f8", "uchar": "u1", "int": "<i4", "uint": "<u4"}
        vertices = faces = 0
        props, element = [], None
        for h in header:
            w = h.split()
            if w[:2] == ["element", "vertex"]:
                vertices, element = int(w[2]), "vertex"
            elif w[:2] == ["element", "face"]:
                faces, element = int(w[2]), "face"
            elif w[0] == "property" and element == "vertex":
                props.append((w[2], sizes[w[1]]))
            elif w[0] == "property" and element == "face":
                count_type, index_type = sizes[w[2]], sizes[w[3]]
        if fmt == "ascii":
            rows = [f.readline().split() for _ in range(vertices)]
            names = [p[0] for p in props]
            v = np.array([[float(r[names.index(a)]) for a in "xyz"] for r in rows])
            t = np.array([[int(x) for x in f.readline().split()[1:4]] for _ in range(faces)])
            return v, t
        vdt = np.dtype(props)
        vert = np.frombuffer(f.read(vertices * vdt.itemsize), dtype=vdt)
        fdt = np.dtype([("n", count_type), ("i", index_type, 3)])
        face = np.frombuffer(f.read(faces * fdt.itemsize), dtype=fdt)
        if np.any(face["n"] != 3):
            raise SystemExit(f"{path}: only triangle faces are supported")
        return np.stack([vert["x"], vert["y"], vert["z"]], 1).astype(float), face["i"].astype(int)


def rotation(w):
    """exp([w]x), Rodrigues."""
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3)
    k = np.asarray(w) / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def random_rotation(rng):
    q = rng.normal(size=4)
    a, b, c, d = q / np.linalg.norm(q)
    return np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                     [2 * (b * c + a * d), a * a - b * b + c * c - d * d, 2 * (c * d - a * b)],
                     [2 * (b * d - a * c), 2 * (c * d + a * b), a * a - b * b - c * c + d * d]])


def displacements(v, t, changes, diameter_mm, crop_px=64, crop_scale=1.4, depth_mm=700, focal_px=286.2,
                  orientations=200, points=4000, seed=0, rotations=None):
    """{name: (moved, less a shift)}: mean crop-pixel displacement of the camera-facing surface of the mesh
    (vertices v in mm, triangles t) under each change (dR, dt_mm) about the model origin, over random orientations
    (or the given model-to-camera `rotations`)."""
    rng = np.random.default_rng(seed)
    A, B, C = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    normal = np.cross(B - A, C - A)
    area = np.linalg.norm(normal, axis=1) / 2
    crop_per_image = crop_px / (crop_scale * diameter_mm * focal_px / depth_mm)
    centre = np.array([0, 0, depth_mm])

    def image(Y):
        Y = Y + centre
        return focal_px * Y[:, :2] / Y[:, 2:3]

    moved = {k: [] for k in changes}
    less_shift = {k: [] for k in changes}
    for R in rotations if rotations is not None else (random_rotation(rng) for _ in range(orientations)):
        w = area * ((normal @ R.T)[:, 2] < 0)  # camera at the origin looking along +z
        if not w.sum() > 0:
            raise ValueError("no triangle faces the camera in one of the orientations")
        tri = rng.choice(len(t), size=points, p=w / w.sum())
        r1, r2 = rng.random((2, points, 1))
        s = np.sqrt(r1)
        X = ((1 - s) * A[tri] + s * (1 - r2) * B[tri] + s * r2 * C[tri]) @ R.T
        base = image(X)
        for k, (dR, dt) in changes.items():
            D = (image(X @ dR.T + dt) - base) * crop_per_image
            moved[k].append(np.linalg.norm(D, axis=1).mean())
            less_shift[k].append(np.linalg.norm(D - D.mean(0), axis=1).mean())
    return {k: (float(np.mean(moved[k])), float(np.mean(less_shift[k]))) for k in changes}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model", help="BOP model PLY (mm)")
    p.add_argument("--diameter-mm", type=float,
                   help="the model's diameter (default: from models_info.json beside the PLY, BOP layout)")
    p.add_argument("--crop-px", type=int, default=64, help="network input side (the demo's 64, the paper's 112)")
    p.add_argument("--crop-scale", type=float, default=1.4, help="crop side / projected diameter")
    p.add_argument("--depth-mm", type=float, default=700, help="object depth (scripts/demo.sh: 700)")
    p.add_argument("--focal-px", type=float, default=286.2, help="focal length (LINEMOD's at 320x240)")
    p.add_argument("--rotation-deg", type=float, default=10, help="size of the rotation changes")
    p.add_argument("--xy-mm", type=float, default=15, help="size of the lateral translation change")
    p.add_argument("--z-mm", type=float, default=30, help="size of the depth change")
    p.add_argument("--orientations", type=int, default=200)
    p.add_argument("--points", type=int, default=4000, help="surface samples per orientation")
    a = p.parse_args()
    if a.diameter_mm is None:
        info_path = os.path.join(os.path.dirname(a.model), "models_info.json")
        obj = os.path.basename(a.model).removeprefix("obj_").removesuffix(".ply").lstrip("0")
        try:
            with open(info_path) as f:
                a.diameter_mm = float(json.load(f)[obj]["diameter"])
        except (OSError, KeyError, ValueError) as e:
            raise SystemExit(f"{info_path}: no diameter for object '{obj}' ({e}); give --diameter-mm")
    v, t = read_ply(a.model)
    th = np.radians(a.rotation_deg)
    changes = {
        f"rotation {a.rotation_deg:g} deg about the line of sight (in-plane)": (rotation([0, 0, th]), np.zeros(3)),
        f"rotation {a.rotation_deg:g} deg about a camera axis across it (out-of-plane)": (
            rotation([th, 0, 0]), np.zeros(3)),
        f"translation {a.xy_mm:g} mm across the line of sight": (np.eye(3), np.array([a.xy_mm, 0, 0])),
        f"translation {a.z_mm:g} mm along it": (np.eye(3), np.array([0, 0, a.z_mm])),
    }
    result = displacements(v, t, changes, a.diameter_mm, a.crop_px, a.crop_scale, a.depth_mm, a.focal_px,
                           a.orientations, a.points)
    crop_per_image = a.crop_px / (a.crop_scale * a.diameter_mm * a.focal_px / a.depth_mm)
    print(f"{a.model}: diameter {a.diameter_mm:g} mm at {a.depth_mm:g} mm, {a.crop_px} px crop "
          f"({crop_per_image:.3f} crop px per image px); mean displacement of the camera-facing surface over "
          f"{a.orientations} orientations, crop px:")
    print(f"{'change':<64} {'moved':>7} {'less a shift':>13}")
    for k, (moved, less_shift) in result.items():
        print(f"{k:<64} {moved:7.2f} {less_shift:13.2f}")


if __name__ == "__main__":
    main()
