"""Colour (Bayer) capture from Python: the same files as the CLI's `--bayer` / `--colour`, the same errors,
and the Dask path equal to the in-process one."""

import numpy as np
import pytest

import codedcam
from conftest import cli_error, cli_json, run, same_file

T, H, W = 9, 32, 36


@pytest.fixture(scope="module")
def colour_sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("colour")
    run("simulate", f"scene:mix:{T}x{H}x{W}:2", "--bayer", "grbg", "--shutter", "pixel-bump", "--bump", 2,
        "--seed", 3, "--read-noise", 0.01, "-o", d / "sim")
    return d / "sim"


def test_colour_scenes_and_simulate_equal_the_cli(colour_sim, tmp):
    v = codedcam.render_scene("mix", T, H, W, seed=2, colour=True)
    assert v.shape == (T, H, W, 3) and v.dtype == np.float32
    run("scene", "mix", "--colour", "--frames", T, "--height", H, "--width", W, "--seed", 2, "-o", tmp / "s.npy")
    same_file(v, tmp / "s.npy", tmp)
    sim = codedcam.simulate(v, shutter="pixel-bump", bump=2, seed=3, read_noise=0.01, bayer="grbg")
    for name in ("coded", "mask", "truth"):
        same_file(sim[name], colour_sim / f"{name}.npy", tmp)


@pytest.mark.parametrize("solver,method,demosaic,joint", [
    ("gap-tv", "planes", "bilinear", {}), ("omp", "planes", "malvar", {}), ("gap-tv", "mosaic", "malvar", {}),
    ("omp", "joint", "malvar", {}),
    ("gap-tv", "joint", "bilinear", dict(joint_iterations=7, joint_weight=(0.2, 0.1), chroma_factor=2.5))])
def test_colour_reconstruct_and_evaluate_equal_the_cli(colour_sim, solver, method, demosaic, joint, tmp):
    flags = {"joint_iterations": ["--joint-iterations", joint.get("joint_iterations")],
             "joint_weight": ["--joint-weight", ":".join(map(str, joint.get("joint_weight", ())))],
             "chroma_factor": ["--chroma-factor", joint.get("chroma_factor")]}
    extra = [v for k in joint for v in flags[k]]
    run("reconstruct", colour_sim / "coded.npy", "--mask", colour_sim / "mask.npy", "--bayer", "grbg", "--solver",
        solver, "--colour-method", method, "--demosaic", demosaic, *extra, "-q", "-o", tmp / "est.npy")
    est = codedcam.reconstruct(codedcam.load_coded(colour_sim / "coded.npy"),
                               codedcam.load_mask(colour_sim / "mask.npy"), solver=solver, bayer="grbg",
                               colour_method=method, demosaic=demosaic, **joint)
    assert est.shape == (T, H, W, 3)
    same_file(est, tmp / "est.npy", tmp)
    truth = np.load(colour_sim / "truth.npy")
    cli = cli_json("eval", "--colour", "--json", colour_sim / "truth.npy", tmp / "est.npy")
    assert codedcam.evaluate(truth, est) == cli


def test_colour_errors_match_the_cli(colour_sim, tmp):
    v = codedcam.render_scene("zoom", T, 16, 16, colour=True)
    with pytest.raises(ValueError, match="rggb"):
        codedcam.simulate(v, shutter="global", bayer="rgb")
    assert "rggb" in cli_error("simulate", "scene:zoom:9x16x16", "--bayer", "rgb", "--shutter", "global",
                               "-o", tmp / "x")
    with pytest.raises(ValueError, match="bayer"):
        codedcam.simulate(v, shutter="global")
    np.save(tmp / "colour.npy", v)
    assert "--bayer" in cli_error("simulate", tmp / "colour.npy", "--shutter", "global", "-o", tmp / "y")
    with pytest.raises(ValueError, match="T, H, W, 3"):
        codedcam.simulate(v[..., 0], shutter="global", bayer="rggb")
    with pytest.raises(ValueError, match="even"):
        codedcam.simulate(np.ascontiguousarray(v[:, :15]), shutter="global", bayer="rggb")
    with pytest.raises(ValueError, match="malvar"):
        codedcam.reconstruct(np.zeros((16, 16), np.float32), np.ones((T, 16, 16), np.uint8), solver="gap-tv",
                             bayer="rggb", demosaic="cubic")
    with pytest.raises(ValueError, match="colour_method='joint' only"):
        codedcam.reconstruct(np.zeros((16, 16), np.float32), np.ones((T, 16, 16), np.uint8), solver="gap-tv",
                             bayer="rggb", colour_method="planes", chroma_factor=2.0)
    assert "--colour-method joint only" in cli_error(
        "reconstruct", colour_sim / "coded.npy", "--mask", colour_sim / "mask.npy", "--bayer", "rggb", "--colour-method",
        "planes", "--chroma-factor", 2, "-o", tmp / "z.npy")
    with pytest.raises(ValueError, match="chroma-factor"):
        codedcam.reconstruct(np.zeros((16, 16), np.float32), np.ones((T, 16, 16), np.uint8), solver="gap-tv",
                             bayer="rggb", chroma_factor=-1.0)


def test_dask_colour_equals_the_in_process_result(colour_sim):
    da = pytest.importorskip("dask.array")
    import codedcam.dask as cdask
    mask = codedcam.load_mask(colour_sim / "mask.npy")
    coded = codedcam.load_coded(colour_sim / "coded.npy")
    stack = np.stack([coded, coded * 0.5])
    out = cdask.reconstruct(da.from_array(stack, chunks=(1, H, W)), mask, solver="gap-tv", bayer="grbg",
                            iterations=10)
    assert out.shape == (2, T, H, W, 3)
    got = out.compute()
    for i in range(2):
        want = codedcam.reconstruct(stack[i], mask, solver="gap-tv", bayer="grbg", iterations=10, threads=1)
        assert np.array_equal(got[i], want)
    flat = cdask.reconstruct(stack, mask, solver="gap-tv", bayer="grbg", iterations=10, layout="flat")
    assert flat.shape == (2 * T, H, W, 3)
    with pytest.raises(ValueError, match="whole images"):
        cdask.reconstruct(da.from_array(stack, chunks=(1, 16, W)), mask, solver="gap-tv", bayer="grbg")


def test_colour_frames_and_gifs_equal_the_cli(colour_sim, tmp):
    run("reconstruct", colour_sim / "coded.npy", "--mask", colour_sim / "mask.npy", "--bayer", "grbg", "--solver",
        "gap-tv", "-q", "-o", tmp / "est.npy", "--png-dir", tmp / "cli-frames", "--gif", tmp / "cli.gif")
    est = np.load(tmp / "est.npy")
    codedcam.save_png_frames(tmp / "py-frames", est)
    codedcam.save_gif(tmp / "py.gif", [est])
    for a, b in zip(sorted((tmp / "cli-frames").iterdir()), sorted((tmp / "py-frames").iterdir())):
        assert a.name == b.name and a.read_bytes() == b.read_bytes()
    assert (tmp / "cli.gif").read_bytes() == (tmp / "py.gif").read_bytes()
    back = codedcam.load_colour_video(tmp / "py-frames")
    assert back.shape == est.shape and np.abs(back - np.clip(est, 0, 1)).max() <= 0.5 / 255 + 1e-6
