#!/usr/bin/env python3
"""The video-SCI benchmark (shifting mask, T = 8, 256 x 256) through the `codedcam` CLI.

For every scene folder given (holding `orig.npy` (N*8, H, W) uint8, `mask.npy` (8, H, W) and `meas.npy`
(N, H, W) as in the public PnP-SCI benchmark files), every coded image is reconstructed with each solver by
`codedcam reconstruct --index I`, scored by `codedcam eval --json` against its 8 truth frames, and PSNR / SSIM
are averaged over all frames of all coded images (the literature's convention). Wall time per coded image is
the reconstruct command's. numpy only slices the truth into per-image files.

    python3 benches/sci_benchmark.py --cli target/release/codedcam --solvers gap-tv,gap-tv3,desci \\
        ../shared/data/sci-benchmark/drop ../shared/data/sci-benchmark/runner
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="+", help="scene folders (orig.npy, mask.npy, meas.npy)")
    ap.add_argument("--cli", default="target/release/codedcam", help="the codedcam binary")
    ap.add_argument("--solvers", default="gap-tv,gap-tv3,desci", help="comma-separated --solver values")
    ap.add_argument("--images", type=int, default=None, help="only the first N coded images of each scene")
    ap.add_argument("--extra", default="", help="extra reconstruct flags for every solver")
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene in args.scenes:
            name = os.path.basename(os.path.normpath(scene))
            orig = np.load(os.path.join(scene, "orig.npy"))
            meas = np.load(os.path.join(scene, "meas.npy"))
            mask = os.path.join(scene, "mask.npy")
            t = np.load(mask).shape[0]
            n = meas.shape[0] if args.images is None else min(args.images, meas.shape[0])
            for k in range(n):
                np.save(os.path.join(tmp, f"{name}_truth{k}.npy"),
                        (orig[t * k:t * (k + 1)].astype(np.float32) / 255.0))
            for solver in args.solvers.split(","):
                psnr, ssim, secs = [], [], []
                for k in range(n):
                    out = os.path.join(tmp, f"{name}_{solver}_{k}.npy")
                    cmd = [args.cli, "reconstruct", os.path.join(scene, "meas.npy"), "--index", str(k),
                           "--mask", mask, "--solver", solver, "-q", "-o", out] + args.extra.split()
                    t0 = time.perf_counter()
                    subprocess.run(cmd, check=True)
                    secs.append(time.perf_counter() - t0)
                    ev = subprocess.run([args.cli, "eval", os.path.join(tmp, f"{name}_truth{k}.npy"), out,
                                         "--json"], check=True, capture_output=True, text=True)
                    r = json.loads(ev.stdout)
                    psnr.append(r["psnr"])
                    ssim.append(r["ssim"])
                row = {"scene": name, "solver": solver, "images": n, "psnr": float(np.mean(psnr)),
                       "ssim": float(np.mean(ssim)), "seconds_per_image": float(np.mean(secs))}
                rows.append(row)
                print(f"{name:8} {solver:8} {row['psnr']:6.2f} dB  SSIM {row['ssim']:.4f}  "
                      f"{row['seconds_per_image']:6.1f} s/image ({n} images)", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    sys.exit(main())
