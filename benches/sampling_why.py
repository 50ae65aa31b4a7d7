#!/usr/bin/env python3
"""Why the regular grid shutter beats the paper's random pixel bump in codedcam's sampling study.

Three single-exposure pixel-wise shutters with the same bump length L, through the `codedcam` CLI:
- `grid`: `mask generate grid --order 3` (3 x 3 blocks, each pixel one slot of L sub-frames, the slots of a
  block a permutation of the frame: every 3 x 3 block covers all T exactly once);
- `pixel-bump`: the paper's generator, `--patch 7` (every 7 x 7 window covers all T);
- `random-bump`: an unconstrained random single bump (each pixel's start uniform in 0..=T-L, independent;
  drawn here with numpy), the third case: no coverage rule at all;
- `shuffled-grid`: the grid's slots with a fresh random permutation in every 3 x 3 block (numpy; needs
  T = 9 L): as random as the pixel bump from block to block, as balanced as the grid within each block.

For each mask the script prints its statistics over all 7 x 7 windows (the reconstruction's patches): the share
of windows that leave a sub-frame unseen; per window, how many of its 49 pixels see each sub-frame (the least,
and the spread as the standard deviation over sub-frames), against the ideal 49 L / T. Then it reconstructs held-out built-in scenes (seeds from 201; the built-in dictionaries were
trained on seeds 1 to 3) and, with `--real DIR`, the first T frames of each folder's `orig.npy`, with OMP over
the built-in dictionary for T (stride `--stride`), noise-free, and prints PSNR per video and the mean.

    python3 benches/sampling_why.py --cli target/release/codedcam --shutters 18:2,36:4 \\
        --real ../shared/data/sci-benchmark/drop --real ../shared/data/sci-benchmark/runner
"""
import argparse
import json
import os
import shutil
import subprocess
import tempfile

import numpy as np


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def window_stats(mask, m=7):
    """Over every m x m window: share leaving a sub-frame unseen, mean least count, mean spread of counts."""
    t, h, w = mask.shape
    c = np.cumsum(np.cumsum(mask.astype(np.int64), axis=1), axis=2)
    c = np.pad(c, ((0, 0), (1, 0), (1, 0)))
    counts = c[:, m:, m:] - c[:, :-m, m:] - c[:, m:, :-m] + c[:, :-m, :-m]  # (T, windows_y, windows_x)
    least = counts.min(axis=0)
    return {
        "uncovered_windows": float((least == 0).mean()),
        "least_count": float(least.mean()),
        "count_spread": float(counts.std(axis=0).mean()),
        "ideal_count": m * m * mask.sum(axis=0).mean() / t,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default="target/release/codedcam")
    ap.add_argument("--shutters", default="18:2,36:4", help="comma-separated T:L")
    ap.add_argument("--scenes", default="mix,occlusion,rotate,zoom")
    ap.add_argument("--seed", type=int, default=201)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--real", action="append", default=[])
    ap.add_argument("--stride", type=int, default=2, help="OMP patch stride")
    ap.add_argument("--mask-seed", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args()
    kinds = ["grid", "pixel-bump", "random-bump", "shuffled-grid"]
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for setting in args.shutters.split(","):
            t, bump = (int(v) for v in setting.split(":"))
            videos = []
            for i, scene in enumerate(args.scenes.split(",")):
                path = os.path.join(tmp, f"{scene}_{t}.npy")
                run([args.cli, "scene", scene, "--frames", str(t), "--height", str(args.size), "--width",
                     str(args.size), "--seed", str(args.seed + i), "-o", path])
                videos.append((f"{scene} (seed {args.seed + i})", path, args.size, args.size))
            for folder in args.real:
                orig = np.load(os.path.join(folder, "orig.npy"))
                name = os.path.basename(os.path.normpath(folder))
                path = os.path.join(tmp, f"{name}_{t}.npy")
                np.save(path, orig[:t].astype(np.float32) / 255.0)
                videos.append((name, path, orig.shape[1], orig.shape[2]))
            for kind in kinds:
                stats = None
                psnr = {}
                for name, path, h, w in videos:
                    mask = os.path.join(tmp, "mask.npy")
                    tt = np.arange(t)[:, None, None]
                    if kind == "random-bump":
                        rng = np.random.default_rng(args.mask_seed)
                        start = rng.integers(0, t - bump + 1, size=(h, w))
                        np.save(mask, ((tt >= start) & (tt < start + bump)).astype(np.uint8))
                    elif kind == "shuffled-grid":
                        if t != 9 * bump:
                            break
                        rng = np.random.default_rng(args.mask_seed)
                        by, bx = -(-h // 3), -(-w // 3)
                        perms = np.argsort(rng.random((by, bx, 9)), axis=2).reshape(by, bx, 3, 3)
                        slot = perms.transpose(0, 2, 1, 3).reshape(3 * by, 3 * bx)[:h, :w]
                        start = slot * bump
                        np.save(mask, ((tt >= start) & (tt < start + bump)).astype(np.uint8))
                    else:
                        extra = ["--order", "3"] if kind == "grid" else ["--patch", "7"]
                        run([args.cli, "mask", "generate", kind, "--frames", str(t), "--height", str(h), "--width",
                             str(w), "--bump", str(bump), "--seed", str(args.mask_seed), "-o", mask] + extra)
                    mk = np.load(mask)
                    assert (mk.sum(axis=0) == bump).all(), f"{kind}: not a single bump of {bump}"
                    if stats is None:
                        stats = window_stats(mk)
                    sim = os.path.join(tmp, "sim")
                    shutil.rmtree(sim, ignore_errors=True)
                    run([args.cli, "simulate", path, "--mask", mask, "-o", sim])
                    est = os.path.join(tmp, "est.npy")
                    if os.path.exists(est):
                        os.remove(est)
                    run([args.cli, "reconstruct", os.path.join(sim, "coded.npy"), "--mask", mask, "--stride",
                         str(args.stride), "--threads", str(args.threads), "-q", "-o", est])
                    ev = subprocess.run([args.cli, "eval", os.path.join(sim, "truth.npy"), est, "--json"],
                                        check=True, capture_output=True, text=True)
                    psnr[name] = json.loads(ev.stdout)["psnr"]
                if not psnr:
                    continue
                row = {"T": t, "L": bump, "shutter": kind, **stats, "psnr": psnr,
                       "mean_psnr": float(np.mean(list(psnr.values())))}
                out.append(row)
                print(row, flush=True)
    names = list(out[0]["psnr"])
    print()
    print("| T, L | shutter | windows with an unseen sub-frame | least count per window | spread of counts | "
          + " | ".join(names) + " | mean |")
    print("|---|---|---|---|---|" + "---|" * (len(names) + 1))
    for r in out:
        print(f"| {r['T']}, {r['L']} | {r['shutter']} | {100 * r['uncovered_windows']:.1f} % | "
              f"{r['least_count']:.2f} (ideal {r['ideal_count']:.2f}) | {r['count_spread']:.2f} | "
              + " | ".join(f"{r['psnr'][n]:.2f}" for n in names) + f" | **{r['mean_psnr']:.2f}** |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
