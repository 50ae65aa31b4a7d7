#!/usr/bin/env python3
"""Whole-capture throughput of `codedcam reconstruct`: coded images per second for an (N, 256, 256) stack,
T = 9, pixel-bump mask, the built-in dictionary (OMP) or no dictionary (GAP-TV), default settings.

The capture is a built-in scene (scene:mix) cut into N consecutive coded images by `codedcam simulate`
(--start 9k); the stack is reconstructed by one `codedcam reconstruct STACK -o ALL.npy` per solver, and the
rate is N over the whole process's wall time.

    python3 benches/capture_throughput.py --cli target/release/codedcam --images 4
"""
import argparse
import os
import subprocess
import tempfile
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default="target/release/codedcam", help="the codedcam binary")
    ap.add_argument("--images", type=int, default=4, help="coded images N in the stack")
    ap.add_argument("--solvers", default="omp,gap-tv")
    a = ap.parse_args()
    t = 9
    with tempfile.TemporaryDirectory() as tmp:
        coded, mask = [], None
        for k in range(a.images):
            sim = os.path.join(tmp, f"sim{k}")
            subprocess.run([a.cli, "simulate", f"scene:mix:{t * a.images}x256x256", "--shutter", "pixel-bump",
                            "--frames", str(t), "--start", str(t * k), "--output", sim],
                           check=True, stdout=subprocess.DEVNULL)
            coded.append(np.load(os.path.join(sim, "coded.npy")))
            mask = os.path.join(sim, "mask.npy")
        stack = os.path.join(tmp, "stack.npy")
        np.save(stack, np.stack(coded).astype(np.float32))
        print(f"{a.images} coded images 256x256, T = {t}, pixel-bump mask, {os.cpu_count()} cores:")
        for solver in a.solvers.split(","):
            out = os.path.join(tmp, f"{solver}.npy")
            t0 = time.perf_counter()
            subprocess.run([a.cli, "reconstruct", stack, "--mask", mask, "--solver", solver, "-q", "-o", out],
                           check=True)
            wall = time.perf_counter() - t0
            assert np.load(out).shape == (t * a.images, 256, 256)
            print(f"  {solver:7s} {wall:7.2f} s  {a.images / wall:7.2f} coded images/s")


if __name__ == "__main__":
    main()
