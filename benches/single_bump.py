#!/usr/bin/env python3
"""Single-bump pixel masks (the paper's shutter) through the `codedcam` CLI: every solver on held-out videos.

For each shutter setting T:L (default 9:2 and 18:3) and each video, a pixel-bump mask (`--patch 7`, mask seed
3) is drawn by `codedcam simulate` (no noise), the coded image is reconstructed by each solver and scored by
`codedcam eval --json` (PSNR over all T frames). The videos are built-in scenes with held-out seeds (the
built-in dictionaries were trained on seeds 1 to 3; default seeds 201 on) and, with `--real DIR`, the first T
frames of the `orig.npy` of each folder given (e.g. drop and runner of the video-SCI benchmark, 256 x 256).
The solvers are `reconstruct --solver` values; `desci:WARM` is desci with `--warm-start WARM`, and
`/FLAG=VALUE` suffixes add flags (e.g. `pnp-dict/--stride=2`). numpy only cuts
the real videos' frames. Prints a Markdown table (PSNR per video, the mean, seconds per coded image).

    python3 benches/single_bump.py --cli target/release/codedcam \\
        --real ../shared/data/sci-benchmark/drop --real ../shared/data/sci-benchmark/runner
"""
import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default="target/release/codedcam", help="the codedcam binary")
    ap.add_argument("--shutters", default="9:2,18:3", help="comma-separated T:L settings")
    ap.add_argument("--scenes", default="mix,occlusion,deform,zoom", help="built-in scenes")
    ap.add_argument("--seed", type=int, default=201, help="first scene seed (one seed per scene, counting up)")
    ap.add_argument("--size", type=int, default=128, help="height and width of the built-in scenes")
    ap.add_argument("--real", action="append", default=[], help="a folder holding orig.npy (N, H, W) uint8")
    ap.add_argument("--solvers", default="gap-tv,gap-tv3,omp,desci:gap-tv3,desci:omp",
                    help="comma-separated solvers; desci:WARM sets --warm-start")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", help="also write the rows to this JSON file")
    args = ap.parse_args()
    solvers = args.solvers.split(",")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for setting in args.shutters.split(","):
            t, bump = (int(v) for v in setting.split(":"))
            videos = []
            for i, scene in enumerate(args.scenes.split(",")):
                if not scene:
                    continue
                path = os.path.join(tmp, f"{scene}_{t}.npy")
                run([args.cli, "scene", scene, "--frames", str(t), "--height", str(args.size), "--width",
                     str(args.size), "--seed", str(args.seed + i), "-o", path])
                videos.append((f"{scene} (seed {args.seed + i})", path))
            for folder in args.real:
                name = os.path.basename(os.path.normpath(folder))
                orig = np.load(os.path.join(folder, "orig.npy"))
                path = os.path.join(tmp, f"{name}_{t}.npy")
                np.save(path, orig[:t].astype(np.float32) / 255.0)
                videos.append((name, path))
            for name, path in videos:
                sim = os.path.join(tmp, "sim")
                if os.path.exists(sim):
                    subprocess.run(["rm", "-rf", sim], check=True)
                run([args.cli, "simulate", path, "--shutter", "pixel-bump", "--frames", str(t), "--bump",
                     str(bump), "--patch", "7", "--seed", "3", "-o", sim])
                row = {"shutter": f"T = {t}, L = {bump}", "video": name, "psnr": {}, "seconds": {}}
                for solver in solvers:
                    spec, *flags = solver.split("/")
                    base, _, warm = spec.partition(":")
                    out = os.path.join(tmp, "out.npy")
                    cmd = [args.cli, "reconstruct", os.path.join(sim, "coded.npy"), "--mask",
                           os.path.join(sim, "mask.npy"), "--solver", base, "--threads", str(args.threads),
                           "-q", "-o", out]
                    if warm:
                        cmd += ["--warm-start", warm]
                    for flag in flags:
                        cmd += flag.split("=", 1)
                    if os.path.exists(out):
                        os.remove(out)
                    t0 = time.perf_counter()
                    run(cmd)
                    row["seconds"][solver] = time.perf_counter() - t0
                    ev = subprocess.run([args.cli, "eval", os.path.join(sim, "truth.npy"), out, "--json"],
                                        check=True, capture_output=True, text=True)
                    row["psnr"][solver] = json.loads(ev.stdout)["psnr"]
                rows.append(row)
                print(row, flush=True)
    print()
    print("| shutter | video | " + " | ".join(solvers) + " |")
    print("|---|---|" + "---|" * len(solvers))
    for r in rows:
        print(f"| {r['shutter']} | {r['video']} | " + " | ".join(f"{r['psnr'][s]:.2f}" for s in solvers) + " |")
    for shutter in dict.fromkeys(r["shutter"] for r in rows):
        sel = [r for r in rows if r["shutter"] == shutter]
        mean = [np.mean([r["psnr"][s] for r in sel]) for s in solvers]
        secs = [np.mean([r["seconds"][s] for r in sel]) for s in solvers]
        print(f"| {shutter} | **mean** | " + " | ".join(f"**{m:.2f}**" for m in mean) + " |")
        print(f"| {shutter} | seconds per image | " + " | ".join(f"{v:.1f}" for v in secs) + " |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
