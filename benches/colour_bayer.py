#!/usr/bin/env python3
"""Colour (Bayer) capture: the plain pipeline against codedcam's, through the `codedcam` CLI.

Every built-in scene is rendered in colour (T = 9 sub-frames, H x W pixels, seed 7), seen through an RGGB
colour filter array and one of two masks (the pixel bump of L = 2 sub-frames, `--shutter pixel-bump --bump
2`, and a CACTI shifting mask: one random binary frame, half open, rolled right by t columns in sub-frame
t), and reconstructed by each pipeline with `codedcam reconstruct --bayer rggb`; `codedcam eval --colour`
scores it (PSNR over all channels, SSIM per channel averaged, means over the frames). numpy only writes the
shifting mask.

    python3 benches/colour_bayer.py --cli target/release/codedcam --size 128

The joint refinement's defaults were chosen with this script on other scenes and masks than the README's
(`--seed 21 --mask-seed 5`, `--only joint --joint-flags "..."`); the README's table is `--seed 7 --mask-seed
1` (the defaults), which the tuning never saw.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

SCENES = ["translate", "rotate", "zoom", "occlusion", "deform", "mix"]
PIPELINES = [
    ("plain: GAP-TV per plane, bilinear", ["--solver", "gap-tv", "--colour-method", "planes", "--demosaic", "bilinear"]),
    ("OMP per plane, Malvar, joint refinement (default)", ["--solver", "omp"]),
    ("OMP per plane, Malvar", ["--solver", "omp", "--colour-method", "planes"]),
    ("OMP per plane, bilinear", ["--solver", "omp", "--colour-method", "planes", "--demosaic", "bilinear"]),
    ("OMP on the mosaic, Malvar", ["--solver", "omp", "--colour-method", "mosaic"]),
    ("gap-tv3 per plane, Malvar", ["--solver", "gap-tv3", "--colour-method", "planes"]),
    ("gap-tv3 per plane, Malvar, joint refinement", ["--solver", "gap-tv3"]),
]


def shifting_mask(t, h, w, seed):
    base = (np.random.default_rng(seed).random((h, w)) < 0.5).astype(np.uint8)
    return np.stack([np.roll(base, k, axis=1) for k in range(t)])


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return r.stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default="target/release/codedcam", help="the codedcam binary")
    ap.add_argument("--size", type=int, default=128, help="H = W of the scenes")
    ap.add_argument("--json", help="also write the rows to this JSON file")
    ap.add_argument("--seed", type=int, default=7, help="the scenes' seed")
    ap.add_argument("--mask-seed", type=int, default=1,
                    help="the pixel-bump mask's seed (the shifting mask's is this + 2)")
    ap.add_argument("--only", help="run only the pipelines whose name contains this")
    ap.add_argument("--joint-flags", default="", help="extra flags for the joint pipelines (tuning)")
    args = ap.parse_args()
    pipelines = [(n, f + (args.joint_flags.split() if "joint" in n else [])) for n, f in PIPELINES
                 if args.only is None or args.only in n]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        shift = os.path.join(tmp, "shifting.npy")
        np.save(shift, shifting_mask(9, args.size, args.size, args.mask_seed + 2))
        masks = [("pixel bump L = 2", ["--shutter", "pixel-bump", "--bump", "2", "--seed", str(args.mask_seed)]),
                 ("shifting", ["--mask", shift])]
        for mask_name, mask_flags in masks:
            for scene in SCENES:
                sim = os.path.join(tmp, f"sim-{scene}")
                spec = f"scene:{scene}:9x{args.size}x{args.size}:{args.seed}"
                run([args.cli, "simulate", spec, "--bayer", "rggb", *mask_flags, "--frames", "9", "-o", sim])
                for name, flags in pipelines:
                    out = os.path.join(tmp, "est.npy")
                    t0 = time.perf_counter()
                    run([args.cli, "reconstruct", f"{sim}/coded.npy", "--mask", f"{sim}/mask.npy",
                         "--bayer", "rggb", *flags, "-q", "-o", out])
                    secs = time.perf_counter() - t0
                    r = json.loads(run([args.cli, "eval", "--colour", "--json", f"{sim}/truth.npy", out]))
                    rows.append(dict(mask=mask_name, scene=scene, pipeline=name, psnr=r["psnr"],
                                     ssim=r["ssim"], seconds=secs))
                    print(f"{mask_name:18} {scene:10} {name:36} {r['psnr']:6.2f} dB {r['ssim']:.4f} "
                          f"{secs:5.1f} s", file=sys.stderr)
    print(f"| pipeline (RGGB, T = 9, {args.size} x {args.size}, 6 colour scenes) | pixel bump L = 2: PSNR / SSIM "
          "| shifting mask: PSNR / SSIM |")
    print("|---|---|---|")
    for name, _ in pipelines:
        cells = []
        for mask_name, _ in masks:
            sel = [r for r in rows if r["pipeline"] == name and r["mask"] == mask_name]
            cells.append(f"{np.mean([r['psnr'] for r in sel]):.2f} / {np.mean([r['ssim'] for r in sel]):.4f}")
        print(f"| {name} | {cells[0]} | {cells[1]} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
