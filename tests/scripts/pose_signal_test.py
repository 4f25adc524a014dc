#!/usr/bin/env python3
"""scripts/pose_signal.py: its PLY reader on a model `vkpose synth objects` writes, and its displacements on a flat
square facing the camera, where they have closed forms. Usage: pose_signal_test.py --vkpose BIN --out DIR"""
import argparse
import math
import os
import re
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "scripts"))
import pose_signal  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--vkpose", required=True)
    p.add_argument("--out", required=True)
    a = p.parse_args()
    failures = []

    def check(ok, what):
        print(("ok   " if ok else "FAIL ") + what)
        if not ok:
            failures.append(what)

    # The reader against the counts vkpose prints for the models it writes (binary PLY, BOP layout).
    log = subprocess.run([a.vkpose, "synth", "objects", "--out", a.out, "--objects", "2,6"], check=True,
                         capture_output=True, text=True).stdout
    for obj, name in ((2, "box"), (6, "drill")):
        m = re.search(rf"obj {obj} {name}: (\d+) vertices, (\d+) triangles", log)
        v, t = pose_signal.read_ply(os.path.join(a.out, "models", f"obj_{obj:06d}.ply"))
        check(m is not None and v.shape == (int(m[1]), 3) and t.shape == (int(m[2]), 3),
              f"obj {obj}: read {len(v)} vertices and {len(t)} triangles, vkpose printed {m and m.groups()}")
        check(t.min() == 0 and t.max() == len(v) - 1, f"obj {obj}: triangle indices span the vertices")

    # A 100 mm square in the plane z = 0, wound to face the camera, seen head-on at 700 mm (identity rotation).
    h, depth, f, crop_px, crop_scale = 50.0, 700.0, 286.2, 64, 1.4
    v = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], float)
    t = np.array([[0, 2, 1], [0, 3, 2]])
    diameter = 2 * math.sqrt(2) * h
    crop_per_image = crop_px / (crop_scale * diameter * f / depth)
    th = math.radians(10)
    changes = {"across": (np.eye(3), np.array([15.0, 0, 0])), "in-plane": (pose_signal.rotation([0, 0, th]),
                                                                          np.zeros(3))}
    r = pose_signal.displacements(v, t, changes, diameter, crop_px, crop_scale, depth, f, points=200000,
                                  rotations=[np.eye(3)])
    # Every point at the same depth moves by f dx / z; no part of that is left after taking out one shift.
    want = f * 15 / depth * crop_per_image
    check(abs(r["across"][0] - want) < 1e-9 * want, f"lateral shift moves every point {r['across'][0]:.6f} px "
          f"(closed form {want:.6f})")
    check(r["across"][1] < 1e-9, f"lateral shift less a shift: {r['across'][1]:.2e} px")
    # In-plane rotation: |D| = 2 sin(th/2) rho, and the mean distance of a uniform square's points from its centre
    # is h (sqrt(2) + asinh(1)) / 3; the mean shift is zero, so both columns agree.
    want = 2 * math.sin(th / 2) * (f * h / depth) * (math.sqrt(2) + math.asinh(1)) / 3 * crop_per_image
    check(abs(r["in-plane"][0] - want) < 0.01 * want, f"in-plane rotation moves {r['in-plane'][0]:.4f} px "
          f"(closed form {want:.4f})")
    check(abs(r["in-plane"][1] - want) < 0.01 * want, f"in-plane rotation less a shift {r['in-plane'][1]:.4f} px")
    # Turned away from the camera, nothing faces it.
    away = np.array([[0, 1, 2], [0, 2, 3]])
    try:
        pose_signal.displacements(v, away, changes, diameter, rotations=[np.eye(3)])
        check(False, "a surface facing away is refused")
    except ValueError as e:
        check("faces the camera" in str(e), f"a surface facing away is refused: {e}")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
