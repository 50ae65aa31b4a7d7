"""The Python results equal the CLI's files byte for byte for the same inputs and seeds."""

import json

import numpy as np
import pytest

import codedcam
from conftest import cli_error, cli_json, run, same_file

T, H, W = 9, 40, 44


@pytest.mark.parametrize("kind", codedcam.shutter_kinds())
def test_masks_and_their_checks(kind, tmp):
    bump = ["--bump", "3"] if kind in ("pixel-bump", "rolling") else []
    run("mask", "generate", kind, "--frames", T, "--height", 24, "--width", 30, "--seed", 3, *bump,
        "-o", tmp / "m.npy")
    m = codedcam.generate_mask(kind, T, 24, 30, bump=3 if bump else None, seed=3)
    assert m.dtype == np.uint8 and m.shape == (T, 24, 30)
    same_file(m, tmp / "m.npy", tmp)
    report = codedcam.check_mask(m, patch=5)
    cli = cli_json("mask", "check", tmp / "m.npy", "--patch", 5, "--json")
    assert report.pop("all_hold") == all(cli[k]["holds"] for k in
                                          ("binary", "single_bump", "uniform_bump_length", "coverage"))
    assert report == cli
    assert np.array_equal(codedcam.load_mask(tmp / "m.npy"), m)


def test_scene_and_scene_specs(tmp):
    run("scene", "zoom", "--frames", 6, "--height", 20, "--width", 24, "--seed", 2, "-o", tmp / "s.npy")
    v = codedcam.render_scene("zoom", 6, 20, 24, seed=2)
    same_file(v, tmp / "s.npy", tmp)
    assert np.array_equal(codedcam.load_video("scene:zoom:6x20x24:2"), v)
    assert np.array_equal(codedcam.load_video(tmp / "s.npy"), v)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    run("scene", "mix", "--frames", 12, "--height", H, "--width", W, "--seed", 1, "-o", d / "video.npy")
    return d / "video.npy"


def test_simulate_with_a_mask_file_and_noise(scene_file, tmp):
    run("mask", "generate", "pixel-bump", "--frames", T, "--height", H, "--width", W, "--bump", 2, "--seed", 4,
        "-o", tmp / "mask.npy")
    run("simulate", scene_file, "--mask", tmp / "mask.npy", "--start", 2, "--read-noise", 2, "--read-noise-unit",
        "grey8", "--photons", 20000, "--bits", 10, "--seed", 6, "-o", tmp / "sim")
    sim = codedcam.simulate(codedcam.load_video(scene_file), mask=codedcam.load_mask(tmp / "mask.npy"), start=2,
                            read_noise=2, read_noise_unit="grey8", photons=20000, bits=10, seed=6)
    for name in ("coded", "mask", "truth"):
        same_file(sim[name], tmp / "sim" / f"{name}.npy", tmp)
    meta = json.loads((tmp / "sim" / "simulate.json").read_text())
    assert (sim["full_scale"], sim["adc_saturated_pixels"]) == (meta["full_scale"], meta["adc_saturated_pixels"])


@pytest.mark.parametrize("shutter", ["pixel-bump", "coded-rolling", "grid", "bernoulli"])
def test_simulate_with_a_shutter(scene_file, shutter, tmp):
    run("simulate", scene_file, "--shutter", shutter, "--frames", T, "--start", 1, "--seed", 5, "--read-noise", 0.01,
        "-o", tmp / "sim")
    sim = codedcam.simulate(codedcam.load_video(scene_file), shutter=shutter, frames=T, start=1, seed=5,
                            read_noise=0.01)
    for name in ("coded", "mask", "truth"):
        same_file(sim[name], tmp / "sim" / f"{name}.npy", tmp)


def test_simulate_with_a_measured_mask(scene_file, tmp):
    m = (codedcam.generate_mask("pixel-bump", T, H, W, seed=2) * np.float32(0.75)).astype(np.float32)
    np.save(tmp / "real.npy", m)
    run("simulate", scene_file, "--mask", tmp / "real.npy", "-o", tmp / "sim")
    sim = codedcam.simulate(codedcam.load_video(scene_file), mask=m)
    assert sim["mask"].dtype == np.float32
    for name in ("coded", "mask", "truth"):
        same_file(sim[name], tmp / "sim" / f"{name}.npy", tmp)


@pytest.mark.parametrize("args,make", [
    (["dct", "--patch", 5, "--frames", 4], lambda: codedcam.dct_dictionary(5, 4)),
    (["dct", "--patch", 5, "--frames", 4, "--atoms", 150], lambda: codedcam.dct_dictionary(5, 4, 150)),
    (["haar", "--patch", 4, "--frames", 3], lambda: codedcam.haar_dictionary(4, 3)),
    (["random", "--patch", 5, "--frames", 4, "--atoms", 70, "--seed", 9],
     lambda: codedcam.random_dictionary(5, 4, 70, seed=9)),
    (["builtin", "--frames", 9], lambda: codedcam.builtin_dictionary(9)),
])
def test_dictionaries(args, make, tmp):
    run("dict", *args, "-o", tmp / "d.npy")
    d = make()
    same_file(d, tmp / "d.npy", tmp)
    assert np.array_equal(codedcam.load_dictionary(tmp / "d.npy"), d)


def test_merge(tmp):
    run("dict", "dct", "--patch", 3, "--frames", 2, "-o", tmp / "a.npy")
    run("dict", "random", "--patch", 3, "--frames", 2, "--atoms", 5, "-o", tmp / "b.npy")
    run("dict", "merge", tmp / "a.npy", tmp / "b.npy", "-o", tmp / "m.npy")
    same_file(codedcam.merge_dictionaries([codedcam.dct_dictionary(3, 2), codedcam.random_dictionary(3, 2, 5)]),
              tmp / "m.npy", tmp)


@pytest.mark.parametrize("extra,kw", [
    (["--augment", "--sparsity", 3], dict(augment=True, sparsity=3)),
    (["--tolerance", 0.02, "--max-atoms", 6, "--init", "dct"], dict(tolerance=0.02, max_atoms=6, init="dct")),
])
def test_train(scene_file, extra, kw, tmp):
    run("train", scene_file, "scene:rotate:8x30x30:3", "--frames", 4, "--patch", 5, "--atoms", 24, "--samples",
        1500, "--iterations", 2, "--seed", 2, "-q", *extra, "-o", tmp / "D.npy")
    videos = [codedcam.load_video(scene_file), codedcam.load_video("scene:rotate:8x30x30:3")]
    d = codedcam.train(videos, frames=4, patch=5, atoms=24, samples=1500, iterations=2, seed=2, **kw)
    same_file(d, tmp / "D.npy", tmp)
    x = codedcam.sample_patches(videos, frames=4, patch=5, samples=1500, seed=2, augment=kw.get("augment", False))
    kw.pop("augment", None)
    same_file(codedcam.train_patches(x, frames=4, patch=5, atoms=24, iterations=2, seed=2, **kw), tmp / "D.npy", tmp)


@pytest.fixture(scope="module")
def captures(scene_file, tmp_path_factory):
    """Coded images of the scene through a pixel-bump, a thin-out, a grid and a bernoulli mask."""
    d = tmp_path_factory.mktemp("captures")
    for kind in ("pixel-bump", "thin-out", "grid", "bernoulli"):
        run("simulate", scene_file, "--shutter", kind, "--frames", T, "--seed", 3, "-o", d / kind)
    run("dict", "dct", "--patch", 7, "--frames", T, "--atoms", 600, "-o", d / "dct.npy")
    return d


@pytest.mark.parametrize("kind,args,kw", [
    ("pixel-bump", [], {}),
    ("pixel-bump", ["--dict", "DCT", "--sparsity", 5, "--tolerance", 0.01, "--stride", 2],
     dict(dictionary="DCT", sparsity=5, tolerance=0.01, stride=2)),
    ("pixel-bump", ["--dict", "DCT", "--no-clip", "--threads", 1], dict(dictionary="DCT", clip=False, threads=2)),
    ("pixel-bump", ["--solver", "gap-tv", "--iterations", 15, "--tv-weight", 0.3],
     dict(solver="gap-tv", iterations=15, tv_weight=0.3)),
    ("pixel-bump", ["--solver", "gap-tv", "--iterations", 12, "--tv-weight", 0.3, "--tv-weight-final", 0.1],
     dict(solver="gap-tv", iterations=12, tv_weight=0.3, tv_weight_final=0.1)),
    ("thin-out", ["--solver", "thin-out"], dict(solver="thin-out")),
    ("grid", ["--solver", "flexible-voxels"], dict(solver="flexible-voxels")),
    ("bernoulli", ["--solver", "p2c2"], dict(solver="p2c2")),
    ("pixel-bump", ["--solver", "gap-tv3", "--iterations", 10, "--temporal-weight", 0.5],
     dict(solver="gap-tv3", iterations=10, temporal_weight=0.5)),
    ("bernoulli", ["--solver", "desci", "--schedule", "25:2,12:2"], dict(solver="desci", schedule=[(25, 2), (12, 2)])),
    ("pixel-bump", ["--solver", "desci", "--warm-start", "omp", "--schedule", "25:2"],
     dict(solver="desci", warm_start="omp", schedule=[(25, 2)])),
    ("pixel-bump", ["--solver", "desci", "--warm-start", "omp", "--dict", "DCT", "--sparsity", 4, "--schedule", "12:2"],
     dict(solver="desci", warm_start="omp", dictionary="DCT", sparsity=4, schedule=[(12, 2)])),
    ("pixel-bump", ["--solver", "pnp-dict", "--dict", "DCT", "--stride", 2, "--schedule", "6:2,3:1"],
     dict(solver="pnp-dict", dictionary="DCT", stride=2, schedule=[(6, 2), (3, 1)])),
])
def test_reconstruct(captures, kind, args, kw, tmp):
    sim = captures / kind
    args = [captures / "dct.npy" if a == "DCT" else a for a in args]
    run("reconstruct", sim / "coded.npy", "--mask", sim / "mask.npy", *args, "-q", "-o", tmp / "out.npy")
    if kw.get("dictionary") == "DCT":
        kw["dictionary"] = codedcam.load_dictionary(captures / "dct.npy")
    est = codedcam.reconstruct(codedcam.load_coded(sim / "coded.npy"), codedcam.load_mask(sim / "mask.npy"), **kw)
    same_file(est, tmp / "out.npy", tmp)


def test_reconstruct_one_image_of_a_stack(captures, tmp):
    coded = codedcam.load_coded(captures / "pixel-bump" / "coded.npy")
    np.save(tmp / "stack.npy", np.stack([coded * 0.5, coded]))
    mask = captures / "pixel-bump" / "mask.npy"
    run("reconstruct", tmp / "stack.npy", "--index", 1, "--mask", mask, "--dict", captures / "dct.npy", "-q",
        "-o", tmp / "out.npy")
    est = codedcam.reconstruct(codedcam.load_coded(tmp / "stack.npy", index=1), codedcam.load_mask(mask),
                               codedcam.load_dictionary(captures / "dct.npy"))
    same_file(est, tmp / "out.npy", tmp)


def test_eval(scene_file, captures, tmp):
    sim = captures / "pixel-bump"
    run("reconstruct", sim / "coded.npy", "--mask", sim / "mask.npy", "--solver", "gap-tv", "--iterations", 5, "-q",
        "-o", tmp / "est.npy")
    cli = cli_json("eval", sim / "truth.npy", tmp / "est.npy", "--json")
    truth, est = codedcam.load_video(sim / "truth.npy"), codedcam.load_video(tmp / "est.npy")
    assert codedcam.evaluate(truth, est) == cli
    assert (codedcam.psnr(truth, est), codedcam.ssim(truth, est), codedcam.rmse(truth, est)) == \
        (cli["psnr"], cli["ssim"], cli["rmse"])


def test_writers_and_readers_round_trip(tmp):
    v = codedcam.render_scene("deform", 4, 16, 20, seed=1)
    codedcam.save_png_frames(tmp / "frames", v, bits=16)
    assert np.abs(codedcam.load_video(tmp / "frames") - v).max() < 1e-4
    codedcam.save_png(tmp / "c.png", v[0])
    assert codedcam.load_coded(tmp / "c.png").dtype == np.float32
    codedcam.save_gif(tmp / "v.gif", [v, v])
    assert (tmp / "v.gif").stat().st_size > 0
    for dt in (np.uint8, np.uint16, np.int32, np.int64, np.float32, np.float64):
        a = (np.arange(24).reshape(2, 3, 4) % 7).astype(dt)
        codedcam.save_npy(tmp / "a.npy", a)
        back = codedcam.load_array(tmp / "a.npy")
        assert back.dtype == dt and np.array_equal(back, a)
        np.save(tmp / "b.npy", a)
        assert (tmp / "a.npy").read_bytes() == (tmp / "b.npy").read_bytes()


def test_check_reports_masks_that_break_constraints(tmp):
    m = codedcam.generate_mask("pixel-bump", T, 16, 16, seed=2)
    bad = m.copy()
    bad[0, 5, 6] = 2
    real = m.astype(np.float32) * np.float32(0.5)
    # A measured mask in [0, 1] is read and reported (not binary: the CLI's exit code 1).
    np.save(tmp / "m.npy", real)
    cli = cli_json("mask", "check", tmp / "m.npy", "--bump", 2, "--json")
    report = codedcam.check_mask(real, bump=2)
    assert report.pop("all_hold") is False and report == cli
    # A value the loaders refuse (a 2) is bad input: ValueError, the CLI's exit code 2, the same message.
    np.save(tmp / "m.npy", bad)
    with pytest.raises(ValueError) as e:
        codedcam.check_mask(bad, bump=2)
    assert str(e.value) in cli_error("mask", "check", tmp / "m.npy", "--bump", 2, "--json")
