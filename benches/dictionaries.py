#!/usr/bin/env python3
"""Dictionaries compared at equal size on held-out video, as a representation and through a pixel-bump shutter.

For each T and each dictionary (`--dict NAME=PATH`, where PATH may hold `{T}`), two figures per video:
- **representation**: `codedcam dict eval --sparsity S --samples P` on the video alone: random non-flat
  M x M x T patches sparse-coded by Batch-OMP with S atoms, the PSNR of their approximation;
- **pixel bump**: the first T frames coded by `codedcam simulate --shutter pixel-bump --patch 7 --seed 3`
  (noise-free, the default bump length max(2, T/9)), reconstructed by `codedcam reconstruct` (OMP, default
  settings: sparsity 10, stride 1) over the dictionary, PSNR over all T frames (`codedcam eval --json`).
The videos are the `orig.npy` (N, H, W) uint8 of each `--real` folder, divided by 255. numpy only cuts frames.
Prints one Markdown table per T; `--json FILE` also writes the rows.

    python3 benches/dictionaries.py --cli target/release/codedcam --frames 9,18 \\
        --dict builtin=dict_t{T}.npy --dict dct=dct_t{T}.npy \\
        --real ../shared/data/sci-benchmark/drop --real ../shared/data/sci-benchmark/runner
"""
import argparse
import json
import os
import subprocess
import tempfile

import numpy as np


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def output(cmd):
    return subprocess.run(cmd, check=True, capture_output=True, text=True).stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default="target/release/codedcam", help="the codedcam binary")
    ap.add_argument("--frames", default="9,18", help="comma-separated T")
    ap.add_argument("--dict", action="append", required=True, help="NAME=PATH, PATH may hold {T}")
    ap.add_argument("--real", action="append", required=True, help="a folder holding orig.npy (N, H, W) uint8")
    ap.add_argument("--sparsity", type=int, default=8, help="atoms per patch of the representation figure")
    ap.add_argument("--samples", type=int, default=20000, help="patches of the representation figure")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    dicts = [d.split("=", 1) for d in args.dict]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for t in (int(v) for v in args.frames.split(",")):
            for folder in args.real:
                name = os.path.basename(os.path.normpath(folder))
                orig = np.load(os.path.join(folder, "orig.npy")).astype(np.float32) / 255.0
                whole = os.path.join(tmp, f"{name}.npy")
                np.save(whole, orig)
                first = os.path.join(tmp, f"{name}_{t}.npy")
                np.save(first, orig[:t])
                sim = os.path.join(tmp, f"sim_{name}_{t}")
                run([args.cli, "simulate", first, "--shutter", "pixel-bump", "--frames", str(t), "--patch", "7",
                     "--seed", "3", "-o", sim])
                for label, pattern in dicts:
                    path = pattern.replace("{T}", str(t))
                    rep = json.loads(output([args.cli, "dict", "eval", whole, "--dict", path, "--sparsity",
                                             str(args.sparsity), "--samples", str(args.samples), "--json"]))
                    out = os.path.join(tmp, "out.npy")
                    if os.path.exists(out):
                        os.remove(out)
                    run([args.cli, "reconstruct", os.path.join(sim, "coded.npy"), "--mask",
                         os.path.join(sim, "mask.npy"), "--dict", path, "--threads", str(args.threads), "-q",
                         "-o", out])
                    ev = json.loads(output([args.cli, "eval", os.path.join(sim, "truth.npy"), out, "--json"]))
                    rows.append({"frames": t, "video": name, "dictionary": label, "atoms": rep[0]["atoms"],
                                 "representation_psnr": rep[0]["psnr"], "pixel_bump_psnr": ev["psnr"]})
    for t in sorted({r["frames"] for r in rows}):
        sub = [r for r in rows if r["frames"] == t]
        videos = list(dict.fromkeys(r["video"] for r in sub))
        print(f"\nT = {t}, M = 7: PSNR (dB), representation ({args.sparsity} atoms) | pixel bump (OMP)\n")
        print("| dictionary | atoms | " + " | ".join(f"{v} repr. | {v} pixel bump" for v in videos)
              + " | mean repr. | mean pixel bump |")
        print("|---|---:|" + "---:|---:|" * len(videos) + "---:|---:|")
        for label, _ in dicts:
            mine = [r for r in sub if r["dictionary"] == label]
            cells = []
            for v in videos:
                r = next(r for r in mine if r["video"] == v)
                cells += [f"{r['representation_psnr']:.2f}", f"{r['pixel_bump_psnr']:.2f}"]
            rep = np.mean([r["representation_psnr"] for r in mine])
            bump = np.mean([r["pixel_bump_psnr"] for r in mine])
            print(f"| {label} | {mine[0]['atoms']} | " + " | ".join(cells) + f" | {rep:.2f} | {bump:.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
