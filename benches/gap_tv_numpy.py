#!/usr/bin/env python3
"""GAP-TV (Yuan, ICIP 2016) in plain NumPy: the reference port that `codedcam reconstruct --solver gap-tv`
is timed against (benches/gap_tv_speed.py).

The same algorithm and parameters as codedcam's GAP-TV, in float32 like the Rust code:

    theta = Phi^T y, ybar = 0, R = sum_t S_t^2 (zeros set to 1)
    repeat: b = Phi theta; ybar += y - b; x = theta + step * Phi^T((ybar - b) / R)
            theta_t = chambolle(x_t, weight_i, tv_iterations) for every sub-frame t

with the TV weight falling geometrically from --tv-weight to --tv-weight-final, and Chambolle's projection
as in scikit-image's `denoise_tv_chambolle` (2D, tau = 1/4, stopping on the relative energy change 2e-4;
Chambolle, J. Math. Imaging Vis. 2004), written out here so that the port is plain NumPy.

    python3 benches/gap_tv_numpy.py coded.npy mask.npy -o video.npy --iterations 40
"""
import argparse

import numpy as np

EPS = 2e-4


def chambolle(f, weight, iterations):
    """Chambolle TV denoising of one (H, W) frame, scikit-image's 2D loop."""
    if weight == 0:
        return f.copy()
    tau = np.float32(0.25)
    weight = np.float32(weight)
    p = np.zeros((2,) + f.shape, dtype=np.float32)
    g = np.zeros_like(p)
    d = np.zeros_like(f)
    u = f.copy()
    e_init = e_prev = 0.0
    for i in range(iterations):
        if i > 0:
            d = -p.sum(0)
            d[1:, :] += p[0, :-1, :]
            d[:, 1:] += p[1, :, :-1]
            u = f + d
            e = float(np.sum(d.astype(np.float64) ** 2))
        else:
            e = 0.0
        g[0, :-1, :] = u[1:, :] - u[:-1, :]
        g[0, -1, :] = 0
        g[1, :, :-1] = u[:, 1:] - u[:, :-1]
        g[1, :, -1] = 0
        norm = np.sqrt(g[0] ** 2 + g[1] ** 2)
        e += weight * float(np.sum(norm, dtype=np.float64))
        den = 1 + norm * tau / weight
        p = (p - tau * g) / den
        e /= f.size
        if i == 0:
            e_init = e_prev = e
        elif abs(e_prev - e) < EPS * e_init:
            break
        else:
            e_prev = e
    return u


def gap_tv(y, mask, iterations, tv_weight, tv_weight_final, tv_iterations, step=1.0):
    """Accelerated GAP-TV of coded image y (H, W) through mask (T, H, W); returns the video (T, H, W)."""
    y = y.astype(np.float32)
    s = mask.astype(np.float32)
    r = np.sum(s * s, axis=0)
    inv_r = np.where(r == 0, np.float32(1), 1 / np.where(r == 0, 1, r)).astype(np.float32)
    theta = s * y
    ybar = np.zeros_like(y)
    for it in range(iterations):
        if iterations > 1 and tv_weight > 0:
            weight = tv_weight * (tv_weight_final / tv_weight) ** (it / (iterations - 1))
        else:
            weight = tv_weight
        b = np.sum(s * theta, axis=0)
        ybar += y - b
        x = theta + np.float32(step) * s * ((ybar - b) * inv_r)
        theta = np.stack([chambolle(x[t], weight, tv_iterations) for t in range(x.shape[0])])
    return theta


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("coded", help="coded image (H, W) .npy, sum of the open sub-frames of [0, 1] video")
    ap.add_argument("mask", help="shutter mask (T, H, W) .npy")
    ap.add_argument("-o", "--output", required=True, help="output video (T, H, W) float32 .npy")
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--tv-weight", type=float, default=0.4)
    ap.add_argument("--tv-weight-final", type=float, default=0.2)
    ap.add_argument("--tv-iterations", type=int, default=5)
    a = ap.parse_args()
    y = np.load(a.coded).astype(np.float32)
    mask = np.load(a.mask)
    video = gap_tv(y, mask, a.iterations, a.tv_weight, a.tv_weight_final, a.tv_iterations)
    np.save(a.output, video.astype(np.float32))


if __name__ == "__main__":
    main()
