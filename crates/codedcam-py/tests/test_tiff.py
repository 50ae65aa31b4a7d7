"""TIFF stacks between codedcam and tifffile (PyPI): what the CLI writes, tifffile reads to the very arrays
the CLI's .npy files hold; what tifffile writes, the CLI reads as it reads the same .npy."""

import numpy as np
import pytest

from conftest import run

tifffile = pytest.importorskip("tifffile", reason="tifffile is in the CI venv; pip install tifffile")

T, H, W = 9, 24, 20


def test_cli_tiff_outputs_read_back_equal_with_tifffile(tmp):
    for ext in ("npy", "tif"):
        run("scene", "rotate", "--frames", T, "--height", H, "--width", W, "--seed", 2, "-o", tmp / f"v.{ext}")
        run("mask", "generate", "pixel-bump", "--frames", T, "--height", H, "--width", W, "--bump", 3,
            "--seed", 1, "-o", tmp / f"m.{ext}")
    video = tifffile.imread(tmp / "v.tif")
    assert video.dtype == np.float32 and video.shape == (T, H, W)
    assert np.array_equal(video, np.load(tmp / "v.npy"))
    with tifffile.TiffFile(tmp / "v.tif") as f:
        assert len(f.pages) == T and f.pages[0].shape == (H, W)
    mask = tifffile.imread(tmp / "m.tif")
    assert mask.dtype == np.uint8 and np.array_equal(mask, np.load(tmp / "m.npy"))

    run("simulate", tmp / "v.npy", "--mask", tmp / "m.npy", "-o", tmp / "sim")
    for ext in ("npy", "tif"):
        run("reconstruct", tmp / "sim" / "coded.npy", "--mask", tmp / "m.tif", "--solver", "gap-tv", "-q",
            "-o", tmp / f"est.{ext}")
    est = tifffile.imread(tmp / "est.tif")
    assert est.dtype == np.float32 and np.array_equal(est, np.load(tmp / "est.npy"))


@pytest.mark.parametrize("dtype,kw", [
    (np.uint8, {}),
    (np.uint16, {"compression": "zlib", "predictor": True}),
    (np.float32, {"tile": (16, 16)}),
])
def test_tifffile_stacks_read_as_the_same_npy(dtype, kw, tmp):
    rng = np.random.default_rng(7)
    if dtype == np.float32:
        video = rng.random((T, 32, 32), dtype=np.float32)
    else:
        video = rng.integers(0, np.iinfo(dtype).max, size=(T, 32, 32), dtype=dtype, endpoint=True)
    tifffile.imwrite(tmp / "v.tif", video, photometric="minisblack", **kw)
    np.save(tmp / "v.npy", video)
    for ext in ("npy", "tif"):
        run("simulate", tmp / f"v.{ext}", "--shutter", "pixel-bump", "--bump", 2, "--patch", 4, "--seed", 3,
            "-o", tmp / f"sim_{ext}")
    for name in ("coded.npy", "truth.npy", "mask.npy"):
        assert (tmp / "sim_tif" / name).read_bytes() == (tmp / "sim_npy" / name).read_bytes(), name
