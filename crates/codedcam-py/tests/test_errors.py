"""Every documented error path raises the documented exception: TypeError for another type or dtype,
ValueError for another number of dimensions, a non-contiguous layout, bad shapes or parameters (with the
library's message, the one the CLI prints), OSError for files."""

import re

import numpy as np
import pytest

import codedcam
from conftest import cli_error, run

T, H, W = 9, 24, 24


@pytest.fixture(scope="module")
def case():
    mask = codedcam.generate_mask("pixel-bump", T, H, W, seed=1)
    video = codedcam.render_scene("mix", T, H, W, seed=1)
    coded = codedcam.simulate(video, mask=mask)["coded"]
    return dict(mask=mask, video=video, coded=coded, dict=codedcam.dct_dictionary(7, T))


@pytest.fixture
def files(case, tmp_path):
    for k in ("mask", "coded", "video"):
        np.save(tmp_path / f"{k}.npy", case[k])
    codedcam.save_dictionary(tmp_path / "dict.npy", case["dict"])
    return tmp_path


def message(excinfo) -> str:
    """The exception's text without an `[Errno N] ` prefix."""
    return re.sub(r"^\[Errno \d+\] ", "", str(excinfo.value))


def _unaligned(a: np.ndarray) -> np.ndarray:
    """A C-contiguous copy of `a` whose data starts one byte into a buffer (not aligned to its dtype)."""
    buf = np.zeros(a.nbytes + 1, np.uint8)
    out = buf[1:].view(a.dtype).reshape(a.shape)
    out[...] = a
    assert out.flags.c_contiguous and not out.flags.aligned
    return out


# --- arrays of the wrong type, dtype, dimensions or layout ------------------------------------------------

@pytest.mark.parametrize("bad,exc,words", [
    (lambda c: c["coded"].tolist(), TypeError, ["coded", "numpy.ndarray", "float32", "list"]),
    (lambda c: c["coded"].astype(np.float64), TypeError, ["coded", "float32", "float64", "astype"]),
    (lambda c: c["coded"].astype(np.float16), TypeError, ["coded", "float32"]),
    (lambda c: c["coded"].astype(">f4"), TypeError, ["coded", "float32"]),
    (lambda c: c["coded"][None], ValueError, ["coded", "2-D", "(1, 24, 24)"]),
    (lambda c: np.asfortranarray(c["coded"]), ValueError, ["coded", "C-contiguous", "ascontiguousarray"]),
    (lambda c: np.repeat(c["coded"], 2, axis=1)[:, ::2], ValueError, ["coded", "C-contiguous"]),
    (lambda c: _unaligned(c["coded"]), ValueError, ["coded", "aligned", "numpy.require"]),
])
def test_coded_argument_is_refused(case, bad, exc, words):
    with pytest.raises(exc) as e:
        codedcam.reconstruct(bad(case), case["mask"], case["dict"])
    for w in words:
        assert w in str(e.value), str(e.value)


@pytest.mark.parametrize("bad,exc,words", [
    (lambda m: m.astype(bool), TypeError, ["mask", "uint8", "float32", "bool"]),
    (lambda m: m.astype(np.int64), TypeError, ["mask", "uint8", "int64"]),
    (lambda m: m.astype(np.float64), TypeError, ["mask", "float64"]),
    (lambda m: m[0], ValueError, ["mask", "3-D", "(T, H, W)"]),
    (lambda m: m.transpose(0, 2, 1), ValueError, ["mask", "C-contiguous"]),
    (lambda m: [m], TypeError, ["mask", "numpy.ndarray", "list"]),
])
def test_mask_argument_is_refused(case, bad, exc, words):
    with pytest.raises(exc) as e:
        codedcam.reconstruct(case["coded"], bad(case["mask"]), case["dict"])
    for w in words:
        assert w in str(e.value), str(e.value)


def test_other_array_arguments_are_refused(case):
    with pytest.raises(TypeError, match="dictionary: expected dtype float32, got float64"):
        codedcam.reconstruct(case["coded"], case["mask"], case["dict"].astype(np.float64))
    with pytest.raises(ValueError, match=r"dictionary: expected a 4-D array \(K, T, M, M\)"):
        codedcam.reconstruct(case["coded"], case["mask"], case["dict"].reshape(441, -1))
    with pytest.raises(TypeError, match="video: expected dtype float32"):
        codedcam.simulate(case["video"].astype(np.float64), mask=case["mask"])
    with pytest.raises(TypeError, match=r"videos\[1\]: expected dtype float32"):
        codedcam.sample_patches([case["video"], case["video"].astype(np.uint8)], frames=T)
    with pytest.raises(ValueError, match="truth: expected a 3-D array"):
        codedcam.evaluate(case["video"][0], case["video"][0])
    with pytest.raises(TypeError, match="array: expected a numeric dtype"):
        codedcam.save_npy("x.npy", np.array(["a"]))
    with pytest.raises(ValueError, match="image: expected a C-contiguous"):
        codedcam.save_png("x.png", case["video"][0].T)


# --- parameters: ValueError with the library's message, which the CLI prints too -------------------------

@pytest.mark.parametrize("kw,flags", [
    (dict(sparsity=0), ["--sparsity", 0]),
    (dict(sparsity=300), ["--sparsity", 300]),
    (dict(stride=8), ["--stride", 8]),
    (dict(tolerance=-1.0), ["--tolerance=-1"]),
    (dict(solver="gap-tv", iterations=0), ["--solver", "gap-tv", "--iterations", 0]),
    (dict(solver="gap-tv", tv_weight=-0.5), ["--solver", "gap-tv", "--tv-weight=-0.5"]),
    (dict(solver="gap-tv", tv_weight=0.3, tv_weight_final=0.0),
     ["--solver", "gap-tv", "--tv-weight", 0.3, "--tv-weight-final", 0]),
    (dict(solver="thin-out"), ["--solver", "thin-out"]),
    (dict(solver="flexible-voxels"), ["--solver", "flexible-voxels"]),
])
def test_reconstruct_parameter_errors_match_the_cli(case, files, kw, flags):
    uses_dict = kw.get("solver", "omp") == "omp"  # a dictionary given to a solver that ignores it is refused
    with pytest.raises(ValueError) as e:
        codedcam.reconstruct(case["coded"], case["mask"], case["dict"] if uses_dict else None, **kw)
    err = cli_error("reconstruct", files / "coded.npy", "--mask", files / "mask.npy",
                    *(["--dict", files / "dict.npy"] if uses_dict else []), *flags, "-q", "-o", files / "out.npy")
    assert str(e.value) in err, f"python: {e.value}\ncli: {err}"


def test_a_dictionary_for_a_solver_that_ignores_it_is_refused(case, files):
    with pytest.raises(ValueError, match="dictionary: solver 'gap-tv' does not use a dictionary"):
        codedcam.reconstruct(case["coded"], case["mask"], case["dict"], solver="gap-tv")
    err = cli_error("reconstruct", files / "coded.npy", "--mask", files / "mask.npy", "--dict", files / "dict.npy",
                    "--solver", "gap-tv", "-q", "-o", files / "out.npy")
    assert "--dict applies to --solver omp and pnp-dict" in err, err


def test_shape_mismatch_and_unknown_names(case):
    with pytest.raises(ValueError, match=r"coded image is \(24, 20\) but the mask is \(9, 24, 24\)"):
        codedcam.reconstruct(np.ascontiguousarray(case["coded"][:, :20]), case["mask"], case["dict"])
    with pytest.raises(ValueError, match="mask vs dictionary"):
        codedcam.reconstruct(case["coded"], case["mask"], codedcam.dct_dictionary(7, 4))
    with pytest.raises(ValueError, match="unknown solver 'magic'; expected one of omp, gap-tv"):
        codedcam.reconstruct(case["coded"], case["mask"], solver="magic")
    with pytest.raises(ValueError, match="unknown kind 'fancy'"):
        codedcam.generate_mask("fancy", T, H, W)
    with pytest.raises(ValueError, match="there is none: built-in dictionaries cover T = 2 to 36"):
        codedcam.reconstruct(case["coded"], codedcam.generate_mask("pixel-bump", 40, H, W))
    with pytest.raises(ValueError, match="read_noise_unit"):
        codedcam.simulate(case["video"], mask=case["mask"], read_noise_unit="volts")
    with pytest.raises(ValueError, match="either mask or shutter"):
        codedcam.simulate(case["video"], mask=case["mask"], shutter="global")
    with pytest.raises(ValueError, match="couples every pixel"):
        codedcam.reconstruct_tile(case["coded"], case["mask"], (0, 0), (H, W), solver="gap-tv")
    with pytest.raises(ValueError, match="does not fit in the 24 x 24 image"):
        codedcam.reconstruct_tile(case["coded"], case["mask"], (5, 0), (H, W), case["dict"])


def test_mask_values_are_checked_as_the_cli_does(case, files):
    bad = case["mask"].copy()
    bad[2, 3, 4] = 2
    with pytest.raises(ValueError, match=r"binary mask holds only 0 and 1; found 2 at \(t, y, x\) = \(2, 3, 4\)"):
        codedcam.reconstruct(case["coded"], bad, case["dict"])
    real = case["mask"].astype(np.float32) * 1.5
    with pytest.raises(ValueError) as e:
        codedcam.reconstruct(case["coded"], real, case["dict"])
    np.save(files / "real.npy", real)
    err = cli_error("reconstruct", files / "coded.npy", "--mask", files / "real.npy", "-o", files / "o.npy")
    assert str(e.value) in err and "mask values must be 0/1 (binary) or lie in [0, 1]" in err


def test_simulate_and_mask_errors_match_the_cli(case, files):
    cases = [
        (dict(shutter="pixel-bump", bump=10), ["--shutter", "pixel-bump", "--bump", 10]),
        (dict(shutter="pixel-bump", bump=1, patch=2), ["--shutter", "pixel-bump", "--bump", 1, "--patch", 2]),
        (dict(shutter="global", frames=12), ["--shutter", "global", "--frames", 12]),
        (dict(mask=np.ascontiguousarray(case["mask"][:, :, :20])), ["--mask", "MASK20"]),
    ]
    np.save(files / "m20.npy", case["mask"][:, :, :20])
    for kw, flags in cases:
        with pytest.raises(ValueError) as e:
            codedcam.simulate(case["video"], **kw)
        flags = [files / "m20.npy" if f == "MASK20" else f for f in flags]
        err = cli_error("simulate", files / "video.npy", *flags, "-o", files / "sim")
        assert str(e.value) in err, f"python: {e.value}\ncli: {err}"
    video = case["video"].copy()
    video[1, 2, 3] = 1.5
    with pytest.raises(ValueError, match=r"video values must lie in \[0, 1\].*found 1.5 at \(t, y, x\) = \(1, 2, 3\)"):
        codedcam.simulate(video, mask=case["mask"])
    with pytest.raises(ValueError) as e:
        codedcam.generate_mask("pixel-bump", T, H, W, bump=0)
    assert str(e.value) in cli_error("mask", "generate", "pixel-bump", "--frames", T, "--height", H, "--width", W,
                                     "--bump", 0, "-o", files / "m.npy")


def test_dictionary_and_training_errors_match_the_cli(case, files):
    with pytest.raises(ValueError) as e:
        codedcam.random_dictionary(3, 2, 0)
    assert str(e.value) in cli_error("dict", "random", "--patch", 3, "--frames", 2, "--atoms", 0, "-o", files / "d.npy")
    with pytest.raises(ValueError, match="atom 0 has norm"):
        codedcam.reconstruct(case["coded"], case["mask"], case["dict"] * 2)
    with pytest.raises(ValueError) as e:
        codedcam.train([case["video"]], frames=T, atoms=500, samples=100)
    assert str(e.value) in cli_error("train", files / "video.npy", "--frames", T, "--atoms", 500, "--samples", 100,
                                     "-q", "-o", files / "D.npy")
    flat = np.full((T, H, W), 0.5, np.float32)
    with pytest.raises(ValueError) as e:
        codedcam.sample_patches([flat], frames=T, samples=10)
    np.save(files / "flat.npy", flat)
    assert str(e.value) in cli_error("train", files / "flat.npy", "--frames", T, "--atoms", 10, "--samples", 10,
                                     "--sparsity", 3, "-q", "-o", files / "D.npy")
    with pytest.raises(ValueError, match="init"):
        codedcam.train([case["video"]], frames=T, atoms=5, samples=100, init="svd")


def test_training_callback_can_stop_and_its_errors_propagate(case):
    seen = []
    d = codedcam.train([case["video"]], frames=2, patch=3, atoms=10, samples=300, iterations=5,
                       callback=lambda i, rms: seen.append(i) or i < 2)
    assert seen == [1, 2] and d.shape == (10, 2, 3, 3)

    def boom(i, rms):
        raise KeyError("from the callback")
    with pytest.raises(KeyError, match="from the callback"):
        codedcam.train([case["video"]], frames=2, patch=3, atoms=10, samples=300, iterations=3, callback=boom)


# --- files: OSError, with codedcam-io's message (the one the CLI prints) ---------------------------------

def test_missing_files_raise_file_not_found(files):
    for load in (codedcam.load_video, codedcam.load_mask, codedcam.load_coded, codedcam.load_array,
                 codedcam.load_dictionary):
        with pytest.raises(FileNotFoundError) as e:
            load(files / "nope.npy")
        assert message(e).startswith(str(files / "nope.npy"))
    with pytest.raises(FileNotFoundError) as e:
        codedcam.load_video(files / "nope.npy")
    assert message(e) in cli_error("simulate", files / "nope.npy", "--shutter", "global", "-o", files / "s")


def test_corrupt_and_unsupported_files_raise_oserror(files):
    (files / "cut.npy").write_bytes((files / "video.npy").read_bytes()[:200])
    with pytest.raises(OSError) as e:
        codedcam.load_video(files / "cut.npy")
    assert "truncated" in str(e.value)
    assert message(e) in cli_error("simulate", files / "cut.npy", "--shutter", "global", "-o", files / "s")
    (files / "notes.txt").write_text("hello")
    with pytest.raises(OSError, match="unknown file type"):
        codedcam.load_mask(files / "notes.txt")
    with pytest.raises(OSError, match="a dictionary must have shape"):
        codedcam.load_dictionary(files / "video.npy")
    with pytest.raises(OSError, match="holds 2 coded images"):
        np.save(files / "stack.npy", np.zeros((2, 4, 4), np.float32))
        codedcam.load_coded(files / "stack.npy")
    with pytest.raises(OSError):
        codedcam.save_npy(files / "no" / "such" / "dir" / "x.npy", np.zeros(3, np.float32))
