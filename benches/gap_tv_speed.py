#!/usr/bin/env python3
"""GAP-TV speed: `codedcam reconstruct --solver gap-tv` against the plain NumPy port (benches/gap_tv_numpy.py),
whole-process, on the same coded image, in one run.

The coded image is a built-in scene (scene:mix, 8 x 256 x 256) through a shifting mask (a random binary
pattern shifted by one pixel per sub-frame, as in the CACTI benchmark masks), made by `codedcam simulate`.
Both programs run the same GAP-TV (accelerated, 40 iterations, Chambolle TV 0.4 -> 0.2, 5 TV iterations),
alternately, --repeats times each; the script prints the median wall time and CPU time (user + system) of
each process, their ratios, and how far apart the two videos are (they differ only by float rounding).

    python3 benches/gap_tv_speed.py --cli target/release/codedcam --repeats 5
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def timed(cmd):
    """Runs cmd; returns (wall seconds, CPU seconds of the child)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"failed ({os.waitstatus_to_exitcode(status)}): {' '.join(cmd)}")
    return wall, ru.ru_utime + ru.ru_stime


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cli", default="target/release/codedcam", help="the codedcam binary")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--threads", type=int, default=None, help="--threads of codedcam [default: all cores]")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rng = np.random.default_rng(0)
        base = (rng.random((256, 256)) < 0.5).astype(np.uint8)
        mask = np.stack([np.roll(base, t, axis=1) for t in range(8)])
        mask_path = os.path.join(tmp, "mask.npy")
        np.save(mask_path, mask)
        sim = os.path.join(tmp, "sim")
        subprocess.run([a.cli, "simulate", "scene:mix:8x256x256", "--mask", mask_path, "--output", sim],
                       check=True, stdout=subprocess.DEVNULL)
        coded = os.path.join(sim, "coded.npy")
        rust_out, np_out = os.path.join(tmp, "rust.npy"), os.path.join(tmp, "numpy.npy")
        common = ["--iterations", str(a.iterations), "--tv-weight", "0.4", "--tv-weight-final", "0.2"]
        rust = [a.cli, "reconstruct", coded, "--mask", mask_path, "--solver", "gap-tv", "-q", "-o", rust_out,
                "--no-clip"] + common
        if a.threads:
            rust += ["--threads", str(a.threads)]
        port = [sys.executable, os.path.join(HERE, "gap_tv_numpy.py"), coded, mask_path, "-o", np_out,
                "--tv-iterations", "5"] + common
        times = {"codedcam": [], "numpy": []}
        for _ in range(a.repeats):
            times["codedcam"].append(timed(rust))
            times["numpy"].append(timed(port))
        x, z = np.load(rust_out), np.load(np_out)
        truth = np.load(os.path.join(sim, "truth.npy"))
        psnr = lambda v: 10 * np.log10(1 / np.mean((np.clip(v, 0, 1) - truth) ** 2))
        med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
               for k, v in times.items()}
        print(f"GAP-TV, 256x256x8, {a.iterations} iterations, {a.repeats} repeats, median whole-process:")
        for k, (w, c) in med.items():
            print(f"  {k:9s} wall {w:6.3f} s   CPU {c:6.3f} s")
        print(f"  ratio (numpy / codedcam): wall {med['numpy'][0] / med['codedcam'][0]:.1f}x, "
              f"CPU {med['numpy'][1] / med['codedcam'][1]:.1f}x")
        print(f"  videos: max |codedcam - numpy| = {np.max(np.abs(x - z)):.2e}; "
              f"PSNR vs truth {psnr(x):.2f} dB (codedcam), {psnr(z):.2f} dB (numpy)")


if __name__ == "__main__":
    main()
