"""High-speed video from a single pixel-wise coded-exposure photograph (Liu et al., TPAMI 2014).

The Python face of the codedcam Rust library: NumPy arrays in and out, in the layout and dtypes of the
project's files, and the same computation as the ``codedcam`` command line (the same inputs and seeds give
the same arrays, byte for byte).

Conventions
-----------
* A video or a mask is ``(T, H, W)``, a coded image ``(H, W)``, a dictionary ``(K, T, M, M)`` (atom ``k`` is a
  ``T x M x M`` space-time patch), a stack of coded images ``(N, H, W)``.
* Videos and coded images are ``float32`` (videos in ``[0, 1]``; a coded image is the plain sum over the
  open sub-frames, so a fully open white pixel reads ``T``); binary masks are ``uint8`` 0/1, measured masks
  ``float32`` in ``[0, 1]``.
* Arrays must be C-contiguous NumPy arrays of exactly the documented dtype: another type or dtype raises
  ``TypeError``, another number of dimensions or a non-contiguous view ``ValueError``; nothing is converted
  silently (use ``numpy.ascontiguousarray`` / ``.astype``).
* Bad shapes or parameters raise ``ValueError`` with the library's message (the text the CLI prints after
  its context); file problems raise ``OSError`` (``FileNotFoundError`` etc. where the system says so), the
  message starting with the path.
* Every random choice takes a seed; results do not depend on the number of threads. The GIL is released
  during every heavy call, so threads of a Python program run in parallel.

Example
-------
>>> import codedcam
>>> video = codedcam.render_scene("mix", 9, 32, 32, seed=1)
>>> mask = codedcam.generate_mask("pixel-bump", 9, 32, 32, bump=2, seed=1)
>>> sim = codedcam.simulate(video, mask=mask)
>>> est = codedcam.reconstruct(sim["coded"], mask)           # OMP over the built-in dictionary for T = 9
>>> est.shape, est.dtype
((9, 32, 32), dtype('float32'))
>>> codedcam.evaluate(video, est)["psnr"] > 20
True

Long captures on a cluster: see :mod:`codedcam.dask`.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _codedcam as _n

__version__: str = _n.__version__

_D = _n.defaults()


def _f32(x: float) -> float:
    """The shortest decimal of a float32 default (0.001, not 0.0010000000474974513)."""
    return float(f"{x:.7g}")


_SPARSITY: int = _D["sparsity"]
_TOLERANCE: float = _f32(_D["tolerance"])
_STRIDE: int = _D["stride"]
_CLIP: bool = _D["clip"]
_PATCH: int = _D["patch"]
_WINDOW: int = _D["window"]
_TRAIN_ITERATIONS: int = _D["train_iterations"]
_SAMPLES: int = _D["samples"]
_AUGMENT: bool = _D["augment"]
_MIN_VARIANCE: float = _f32(_D["min_variance"])
_SCENE_T, _SCENE_H, _SCENE_W = _D["scene"]

PathLike = Union[str, "os.PathLike[str]"]

__all__ = [
    "shutter_kinds", "generate_mask", "check_mask", "scene_names", "render_scene", "simulate",
    "solvers", "reconstruct", "reconstruct_tile", "check_tiling",
    "dct_dictionary", "haar_dictionary", "random_dictionary", "builtin_dictionary", "builtin_dictionaries",
    "merge_dictionaries", "sample_patches", "train", "train_patches",
    "evaluate", "psnr", "ssim", "rmse",
    "load_video", "load_mask", "load_coded", "load_array", "load_dictionary",
    "save_npy", "save_dictionary", "save_png", "save_png_frames", "save_gif",
    "study", "features",
]


# --- masks and scenes -----------------------------------------------------------------------------------

def shutter_kinds() -> List[str]:
    """The shutter kinds: the paper's six sampling functions, then the baselines' own masks.

    >>> codedcam.shutter_kinds()[:3]
    ['global', 'flutter', 'rolling']
    """
    return _n.shutter_kinds()


def generate_mask(kind: str, frames: int, height: int, width: int, *, bump: Optional[int] = None,
                  patch: int = _WINDOW, order: Optional[int] = None, seed: int = 0) -> np.ndarray:
    """A binary shutter mask ``(T, H, W)`` ``uint8`` (``codedcam mask generate``).

    ``kind`` is one of :func:`shutter_kinds`; ``bump`` the bump length L in sub-frames (default
    ``max(2, T // 9)``); ``patch`` the window M of the pixel-bump coverage rule (every M x M window covers
    all T sub-frames); ``order`` the grid block side, the number of coded-rolling sub-images or the thin-out
    factor; ``seed`` fixes the random draws.

    >>> m = codedcam.generate_mask("pixel-bump", 9, 16, 16, bump=2, seed=1)
    >>> m.shape, m.dtype, int(m.sum(axis=0).max())
    ((9, 16, 16), dtype('uint8'), 2)
    """
    return _n.generate_mask(kind, frames, height, width, bump=bump, patch=patch, order=order, seed=seed)


def check_mask(mask: np.ndarray, *, bump: Optional[int] = None, patch: int = _WINDOW) -> Dict[str, Any]:
    """Checks a mask ``(T, H, W)`` (``uint8`` or ``float32``) against the sensor's constraints, as
    ``codedcam mask check --json``: a dict with ``binary``, ``single_bump``, ``uniform_bump_length`` and
    ``coverage`` (each with ``holds``, ``violations``, ``checked``, ``detail``), ``shape``, ``patch`` and
    ``all_hold``.

    >>> codedcam.check_mask(codedcam.generate_mask("pixel-bump", 9, 16, 16, seed=1))["all_hold"]
    True
    """
    return _n.check_mask(mask, bump=bump, patch=patch)


def scene_names() -> List[str]:
    """The built-in synthetic scenes.

    >>> "mix" in codedcam.scene_names()
    True
    """
    return _n.scene_names()


def render_scene(name: str, frames: int = _SCENE_T, height: int = _SCENE_H, width: int = _SCENE_W, *,
                 seed: int = 0, colour: bool = False) -> np.ndarray:
    """A built-in synthetic scene ``(T, H, W)`` ``float32`` in ``[0, 1]`` (``codedcam scene``; the same as
    the input ``scene:NAME:TxHxW:SEED``); with ``colour`` the colour scene ``(T, H, W, 3)`` (``codedcam
    scene --colour``).

    >>> codedcam.render_scene("rotate", 4, 8, 8).shape
    (4, 8, 8)
    >>> codedcam.render_scene("rotate", 4, 8, 8, colour=True).shape
    (4, 8, 8, 3)
    """
    return _n.render_scene(name, frames, height, width, seed=seed, colour=colour)


# --- simulation -----------------------------------------------------------------------------------------

def simulate(video: np.ndarray, *, mask: Optional[np.ndarray] = None, shutter: Optional[str] = None,
             frames: Optional[int] = None, start: int = 0, bump: Optional[int] = None, patch: int = _WINDOW,
             order: Optional[int] = None, seed: int = 0, read_noise: float = 0.0,
             read_noise_unit: str = "fullscale", photons: Optional[float] = None,
             bits: Optional[int] = None, bayer: Optional[str] = None) -> Dict[str, Any]:
    """Simulates a coded-exposure capture of ``video`` ``(T, H, W)`` ``float32`` in ``[0, 1]``
    (``codedcam simulate``).

    Give either ``mask`` (``(T, H, W)``, ``uint8`` or ``float32``) or ``shutter`` (a kind of
    :func:`shutter_kinds`, drawn with ``bump``, ``patch``, ``order`` and ``seed``). ``frames`` sub-frames from
    frame ``start`` are captured (default: the mask's T, or every frame). The sensor adds Gaussian read noise
    ``read_noise`` (``read_noise_unit`` ``"fullscale"``: a fraction of full scale; ``"grey8"``: grey levels
    of an 8-bit image of full scale), Poisson photon noise with ``photons`` electrons at full scale, and
    quantises to ``bits`` bits; its noise is seeded from ``seed``. With ``bayer`` (``"rggb"``, ``"bggr"``,
    ``"grbg"``, ``"gbrg"``) ``video`` is a colour video ``(T, H, W, 3)`` seen through that colour filter
    array before the shutter (``codedcam simulate --bayer``): ``coded`` is one mosaicked plane and ``truth``
    is ``(T, H, W, 3)``.

    Returns a dict: ``coded`` ``(H, W)`` ``float32``, ``mask`` ``(T, H, W)``, ``truth`` ``(T, H, W)``
    ``float32`` (the frames used), ``full_scale`` and ``adc_saturated_pixels``.

    >>> v = codedcam.render_scene("mix", 9, 16, 16)
    >>> sim = codedcam.simulate(v, shutter="pixel-bump", bump=2, seed=3, read_noise=2, read_noise_unit="grey8")
    >>> sim["coded"].shape, sim["mask"].dtype, sim["full_scale"]
    ((16, 16), dtype('uint8'), 2.0)
    """
    return _n.simulate(video, mask=mask, shutter=shutter, frames=frames, start=start, bump=bump, patch=patch,
                       order=order, seed=seed, read_noise=read_noise, read_noise_unit=read_noise_unit,
                       photons=photons, bits=bits, bayer=bayer)


def features() -> List[str]:
    """The optional file formats this build reads: ``"hdf5"`` (MATLAB v7.3 ``.mat``), ``"ffmpeg"`` (video
    files). A wheel built with ``maturin build --features hdf5`` (Debian's ``libhdf5-dev`` installed) lists
    ``"hdf5"``; without it a v7.3 file raises ``OSError`` naming the feature.

    >>> set(codedcam.features()) <= {"hdf5", "ffmpeg"}
    True
    """
    return _n.features()


# --- reconstruction -------------------------------------------------------------------------------------

def solvers() -> List[str]:
    """The reconstruction methods.

    >>> codedcam.solvers()
    ['omp', 'gap-tv', 'thin-out', 'flexible-voxels', 'p2c2', 'gap-tv3', 'desci', 'pnp-dict']
    """
    return _n.solvers()


def reconstruct(coded: np.ndarray, mask: np.ndarray, dictionary: Optional[np.ndarray] = None, *,
                solver: str = "omp", sparsity: int = _SPARSITY, tolerance: float = _TOLERANCE,
                stride: int = _STRIDE, iterations: Optional[int] = None, tv_weight: Optional[float] = None,
                tv_weight_final: Optional[float] = None, threads: Optional[int] = None,
                clip: bool = _CLIP, temporal_weight: Optional[float] = None, preset: str = "fast",
                schedule: Optional[List[Tuple[float, int]]] = None, warm_start: str = "gap-tv",
                bayer: Optional[str] = None, colour_method: str = "joint", demosaic: str = "malvar", joint_iterations: Optional[int] = None,
                joint_weight: Optional[Tuple[float, float]] = None,
                chroma_factor: Optional[float] = None) -> np.ndarray:
    """The video ``(T, H, W)`` ``float32`` from one coded image ``(H, W)`` ``float32`` and its mask
    ``(T, H, W)`` (``codedcam reconstruct``).

    With ``bayer`` the coded image is a colour capture through that Bayer pattern and the result is a colour
    video ``(T, H, W, 3)`` (``codedcam reconstruct --bayer``): ``colour_method`` ``"planes"`` (each Bayer
    sub-lattice reconstructed alone) or ``"mosaic"`` (the whole mosaicked plane), then every frame
    demosaicked by ``demosaic`` ``"malvar"`` (Malvar-He-Cutler) or ``"bilinear"``; ``"joint"`` (the
    default) is ``"planes"`` followed by GAP on the full-resolution colour video with a luminance-chrominance
    TV prior: ``joint_iterations`` (30), ``joint_weight`` ``(first, last)`` luminance TV weights (0.15, 0.05)
    and ``chroma_factor`` (4, the chrominance weight over the luminance one).

    ``solver``: ``"omp"`` (the paper's per-patch OMP over ``dictionary`` ``(K, T, M, M)``; default the
    built-in dictionary for the mask's T), ``"gap-tv"``, ``"thin-out"`` (thin-out mask), ``"flexible-voxels"``
    (grid mask), ``"p2c2"``, ``"gap-tv3"`` (GAP with spatio-temporal TV; ``temporal_weight``, default 1) or
    ``"desci"`` (GAP with the nonlocal low-rank prior; ``preset`` ``"fast"`` or ``"paper"``, or a
    ``schedule`` of ``(grey levels, iterations)`` stages; ``warm_start`` ``"gap-tv"`` (DeSCI's own),
    ``"gap-tv3"`` or ``"omp"``, over ``dictionary`` or the built-in one: the best on single-bump pixel masks)
    or ``"pnp-dict"`` (GAP with the learned-dictionary patch prior over ``dictionary`` or the built-in one,
    patches every ``stride`` pixels, warm-started from OMP; ``schedule`` as for desci). OMP: at most ``sparsity`` atoms per patch, stop at a residual of
    ``tolerance`` times the coded patch's norm, patches every ``stride`` pixels. GAP-TV: ``iterations``, TV
    weight from ``tv_weight`` (0.4) to ``tv_weight_final`` (0.2; a lone ``tv_weight`` fixes both).
    ``threads``: worker threads (default all cores; the result is the same). ``clip``: clip to ``[0, 1]``.

    >>> mask = codedcam.generate_mask("pixel-bump", 9, 24, 24, seed=1)
    >>> coded = codedcam.simulate(codedcam.render_scene("mix", 9, 24, 24), mask=mask)["coded"]
    >>> codedcam.reconstruct(coded, mask, codedcam.dct_dictionary(7, 9), sparsity=6).shape
    (9, 24, 24)
    >>> codedcam.reconstruct(coded, mask, solver="gap-tv", iterations=10).dtype
    dtype('float32')
    >>> rgb = codedcam.simulate(codedcam.render_scene("mix", 9, 24, 24, colour=True), mask=mask, bayer="rggb")
    >>> codedcam.reconstruct(rgb["coded"], mask, solver="gap-tv", iterations=10, bayer="rggb").shape
    (9, 24, 24, 3)
    """
    return _n.reconstruct(coded, mask, dictionary, solver=solver, sparsity=sparsity, tolerance=tolerance,
                          stride=stride, iterations=iterations, tv_weight=tv_weight,
                          tv_weight_final=tv_weight_final, threads=threads, clip=clip,
                          temporal_weight=temporal_weight, preset=preset, schedule=schedule,
                          warm_start=warm_start, bayer=bayer, colour_method=colour_method, demosaic=demosaic, joint_iterations=joint_iterations,
                          joint_weight=joint_weight, chroma_factor=chroma_factor)


def reconstruct_tile(coded: np.ndarray, mask: np.ndarray, origin: Tuple[int, int], image: Tuple[int, int],
                     dictionary: Optional[np.ndarray] = None, *, solver: str = "omp", sparsity: int = _SPARSITY,
                     tolerance: float = _TOLERANCE, stride: int = _STRIDE, threads: Optional[int] = None,
                     clip: bool = _CLIP) -> np.ndarray:
    """One tile of a larger image (what :func:`codedcam.dask.reconstruct` runs per chunk): ``coded``
    ``(h, w)`` and ``mask`` ``(T, h, w)`` are the part of a whole ``image = (H, W)`` starting at
    ``origin = (y, x)``. With the whole image's patch grid, the result over the tile's core (``M - 1``
    pixels in from every tile edge that is not an image edge) equals :func:`reconstruct` of the whole image
    there, bit for bit, for any stride. Only ``solver="omp"`` is local enough for that (others raise
    ``ValueError``).

    >>> mask = codedcam.generate_mask("pixel-bump", 9, 40, 40, seed=1)
    >>> coded = codedcam.simulate(codedcam.render_scene("mix", 9, 40, 40), mask=mask)["coded"]
    >>> d = codedcam.dct_dictionary(7, 9)
    >>> whole = codedcam.reconstruct(coded, mask, d)
    >>> part = codedcam.reconstruct_tile(coded[:26], mask[:, :26].copy(), (0, 0), (40, 40), d)
    >>> bool((part[:, :20] == whole[:, :20]).all())    # rows 0..20 are at least M - 1 = 6 from the cut
    True
    """
    return _n.reconstruct_tile(coded, mask, origin, image, dictionary, solver=solver, sparsity=sparsity,
                               tolerance=tolerance, stride=stride, threads=threads, clip=clip)


def check_tiling(solver: str) -> None:
    """Raises ``ValueError`` (saying why) unless ``solver`` reconstructs a tile exactly as the whole image.

    >>> codedcam.check_tiling("omp")
    """
    _n.check_tiling(solver)


# --- dictionaries ---------------------------------------------------------------------------------------

def dct_dictionary(patch: int, frames: int, atoms: Optional[int] = None) -> np.ndarray:
    """The orthonormal 3D DCT-II ``(M*M*T, T, M, M)`` ``float32``, or the over-complete DCT with ``atoms``
    atoms (``codedcam dict dct``).

    >>> codedcam.dct_dictionary(7, 9).shape
    (441, 9, 7, 7)
    """
    return _n.analytic_dictionary("dct", patch, frames, atoms=atoms)


def haar_dictionary(patch: int, frames: int) -> np.ndarray:
    """The orthonormal unbalanced 3D Haar basis ``(M*M*T, T, M, M)`` ``float32`` (``codedcam dict haar``).

    >>> codedcam.haar_dictionary(4, 2).shape
    (32, 2, 4, 4)
    """
    return _n.analytic_dictionary("haar", patch, frames)


def random_dictionary(patch: int, frames: int, atoms: int, *, seed: int = 0) -> np.ndarray:
    """``atoms`` i.i.d. Gaussian unit-norm atoms ``(K, T, M, M)`` ``float32`` (``codedcam dict random``).

    >>> d = codedcam.random_dictionary(3, 2, 50, seed=1)
    >>> round(float((d.reshape(50, -1) ** 2).sum(axis=1).mean()), 4)
    1.0
    """
    return _n.analytic_dictionary("random", patch, frames, atoms=atoms, seed=seed)


def builtin_dictionary(frames: int) -> np.ndarray:
    """The built-in dictionary for ``frames`` sub-frames (what OMP uses by default), ``(K, T, M, M)``
    ``float32``: the learned one shipped for T = 9 and 18, for the other T from 2 to 36 the nearest shipped
    one resampled in time by area; ``ValueError`` outside 2 to 36 (``codedcam dict builtin``).

    >>> codedcam.builtin_dictionary(9).shape
    (2048, 9, 7, 7)
    >>> codedcam.builtin_dictionary(8).shape[1:]
    (8, 7, 7)
    """
    return _n.builtin_dictionary(frames)


def builtin_dictionaries() -> List[Dict[str, Any]]:
    """The shipped dictionaries: dicts with ``frames``, ``patch``, ``atoms`` and ``description``.

    >>> [d["frames"] for d in codedcam.builtin_dictionaries()]
    [9, 18]
    """
    return _n.builtin_dictionaries()


def merge_dictionaries(dictionaries: Sequence[np.ndarray]) -> np.ndarray:
    """Concatenates dictionaries of the same T and M (``codedcam dict merge``).

    >>> codedcam.merge_dictionaries([codedcam.dct_dictionary(3, 2)] * 2).shape
    (36, 2, 3, 3)
    """
    return _n.merge_dictionaries(list(dictionaries))


# --- training -------------------------------------------------------------------------------------------

def sample_patches(videos: Sequence[np.ndarray], *, frames: int, patch: int = _PATCH, samples: int = _SAMPLES,
                   augment: bool = _AUGMENT, min_variance: float = _MIN_VARIANCE, seed: int = 0) -> np.ndarray:
    """The training patches ``(P, T*M*M)`` ``float32`` (time-major rows) that ``codedcam train`` draws from
    ``videos`` (each ``(T, H, W)`` ``float32``) before K-SVD: uniform over every position of every video,
    near-flat ones (variance below ``min_variance``) skipped, with ``augment`` one of the 16 orientations and
    playback directions.

    >>> v = codedcam.render_scene("mix", 9, 32, 32)
    >>> codedcam.sample_patches([v], frames=9, samples=100, seed=1).shape
    (100, 441)
    """
    return _n.sample_patches(list(videos), frames=frames, patch=patch, samples=samples, augment=augment,
                             min_variance=min_variance, seed=seed)


def train(videos: Sequence[np.ndarray], *, frames: int, atoms: int, patch: int = _PATCH,
          sparsity: Optional[int] = None, tolerance: Optional[float] = None, max_atoms: Optional[int] = None,
          iterations: int = _TRAIN_ITERATIONS, samples: int = _SAMPLES, augment: bool = _AUGMENT,
          min_variance: float = _MIN_VARIANCE, init: str = "data", seed: int = 0,
          callback: Optional[Callable[[int, float], Optional[bool]]] = None) -> np.ndarray:
    """Learns a dictionary ``(K, T, M, M)`` ``float32`` from ``videos`` with K-SVD (``codedcam train``).

    Coding is sparsity-limited (``sparsity`` atoms per patch, default 8) or, with ``tolerance`` (RMS error
    per sample, video units), error-limited with at most ``max_atoms`` atoms. ``init``: ``"data"`` (random
    training patches) or ``"dct"``. ``callback(iteration, rms_error)`` runs after every iteration; returning
    ``False`` stops there (Ctrl-C stops too).

    >>> v = codedcam.render_scene("mix", 9, 32, 32)
    >>> codedcam.train([v], frames=2, patch=3, atoms=20, samples=400, iterations=2).shape
    (20, 2, 3, 3)
    """
    return _n.train(list(videos), frames=frames, atoms=atoms, patch=patch, sparsity=sparsity, tolerance=tolerance,
                    max_atoms=max_atoms, iterations=iterations, samples=samples, augment=augment,
                    min_variance=min_variance, init=init, seed=seed, callback=callback)


def train_patches(patches: np.ndarray, *, frames: int, atoms: int, patch: int = _PATCH,
                  sparsity: Optional[int] = None, tolerance: Optional[float] = None,
                  max_atoms: Optional[int] = None, iterations: int = _TRAIN_ITERATIONS, init: str = "data",
                  seed: int = 0, callback: Optional[Callable[[int, float], Optional[bool]]] = None) -> np.ndarray:
    """K-SVD on training patches ``(P, T*M*M)`` ``float32`` (from :func:`sample_patches` or
    :func:`codedcam.dask.sample_patches`); with the same parameters, ``train`` is ``sample_patches`` then this.

    >>> x = codedcam.sample_patches([codedcam.render_scene("mix", 9, 32, 32)], frames=2, patch=3, samples=400)
    >>> codedcam.train_patches(x, frames=2, patch=3, atoms=20, iterations=1).shape
    (20, 2, 3, 3)
    """
    return _n.train_patches(patches, frames=frames, atoms=atoms, patch=patch, sparsity=sparsity,
                            tolerance=tolerance, max_atoms=max_atoms, iterations=iterations, seed=seed,
                            init=init, callback=callback)


# --- metrics --------------------------------------------------------------------------------------------

def evaluate(truth: np.ndarray, estimate: np.ndarray) -> Dict[str, Any]:
    """PSNR (peak 1), SSIM (Wang et al. 2004) and the paper's normalised RMSE of ``estimate`` against
    ``truth``, both ``(T, H, W)`` ``float32`` (``codedcam eval --json``): a dict with the per-frame means
    ``psnr``, ``ssim``, ``rmse``, the whole-volume ``psnr_volume`` and ``rmse_volume``, and ``per_frame``.
    An exact frame's PSNR is ``None`` (infinite). Colour videos ``(T, H, W, 3)`` are compared as ``codedcam
    eval --colour`` does: PSNR and RMSE over all three channels, SSIM per channel averaged.

    >>> v = codedcam.render_scene("mix", 4, 16, 16)
    >>> sorted(codedcam.evaluate(v, v * 0.9).keys())
    ['per_frame', 'psnr', 'psnr_volume', 'rmse', 'rmse_volume', 'ssim']
    """
    if np.ndim(truth) == 4 and np.ndim(estimate) == 4:
        return _n.evaluate_colour(truth, estimate)
    return _n.evaluate(truth, estimate)


def psnr(truth: np.ndarray, estimate: np.ndarray) -> float:
    """Mean per-frame PSNR in dB (peak 1) of two ``(T, H, W)`` ``float32`` videos.

    >>> v = codedcam.render_scene("mix", 4, 16, 16)
    >>> codedcam.psnr(v, v) == float("inf")
    True
    """
    return _n.psnr(truth, estimate)


def ssim(truth: np.ndarray, estimate: np.ndarray) -> float:
    """Mean per-frame SSIM (11 x 11 Gaussian window, sigma 1.5, data range 1).

    >>> v = codedcam.render_scene("mix", 4, 16, 16)
    >>> codedcam.ssim(v, v)
    1.0
    """
    return _n.ssim(truth, estimate)


def rmse(truth: np.ndarray, estimate: np.ndarray) -> float:
    """Mean per-frame RMSE normalised by the truth's range (the paper's).

    >>> v = codedcam.render_scene("mix", 4, 16, 16)
    >>> codedcam.rmse(v, v)
    0.0
    """
    return _n.rmse(truth, estimate)


# --- files ----------------------------------------------------------------------------------------------

def load_video(path: PathLike, var: Optional[str] = None) -> np.ndarray:
    """A video ``(T, H, W)`` ``float32`` from ``.npy``, a folder of PNG frames, a MATLAB ``.mat`` (variable
    ``var``; MATLAB's (H, W, T) is transposed), or a built-in scene ``"scene:NAME[:TxHxW[:SEED]]"``;
    integer data is divided by its type's maximum; values must lie in ``[0, 1]``.

    >>> codedcam.load_video("scene:mix:4x8x8:1").shape
    (4, 8, 8)
    """
    return _n.load_video(os.fspath(path), var)


def load_colour_video(path: PathLike, var: Optional[str] = None) -> np.ndarray:
    """A colour video ``(T, H, W, 3)`` ``float32`` from ``.npy`` (``float`` in ``[0, 1]``, ``uint8`` or
    ``uint16``), a folder of RGB PNG frames, or a built-in scene ``"scene:NAME[:TxHxW[:SEED]]"`` rendered in
    colour: the colour inputs of ``codedcam simulate --bayer``.

    >>> codedcam.load_colour_video("scene:mix:4x8x8:1").shape
    (4, 8, 8, 3)
    """
    return _n.load_colour_video(os.fspath(path), var)


def load_mask(path: PathLike, var: Optional[str] = None) -> np.ndarray:
    """A mask ``(T, H, W)``: ``uint8`` when binary (0/1, or black and white PNG frames), ``float32`` when
    measured (values in ``[0, 1]``).

    >>> import tempfile, os.path
    >>> p = os.path.join(tempfile.mkdtemp(), "m.npy")
    >>> codedcam.save_npy(p, codedcam.generate_mask("grid", 9, 6, 6))
    >>> codedcam.load_mask(p).dtype
    dtype('uint8')
    """
    return _n.load_mask(os.fspath(path), var)


def load_coded(path: PathLike, var: Optional[str] = None, index: Optional[int] = None) -> np.ndarray:
    """One coded image ``(H, W)`` ``float32`` (stored values) from a file holding an image or a stack
    ``(N, H, W)``; ``index`` picks an image of a stack.

    >>> import tempfile, os.path
    >>> p = os.path.join(tempfile.mkdtemp(), "stack.npy")
    >>> codedcam.save_npy(p, np.zeros((3, 4, 4), np.float32))
    >>> codedcam.load_coded(p, index=2).shape
    (4, 4)
    """
    return _n.load_coded(os.fspath(path), var, index)


def load_array(path: PathLike, var: Optional[str] = None) -> np.ndarray:
    """Any supported file as an array of its stored dtype and shape.

    >>> import tempfile, os.path
    >>> p = os.path.join(tempfile.mkdtemp(), "a.npy")
    >>> codedcam.save_npy(p, np.arange(6, dtype=np.int16).reshape(2, 3))
    >>> codedcam.load_array(p).dtype
    dtype('int16')
    """
    return _n.load_array(os.fspath(path), var)


def load_dictionary(path: PathLike) -> np.ndarray:
    """A dictionary file ``(K, T, M, M)`` (``float32`` or ``float64``, unit-norm atoms) as ``float32``.

    >>> import tempfile, os.path
    >>> p = os.path.join(tempfile.mkdtemp(), "d.npy")
    >>> codedcam.save_dictionary(p, codedcam.dct_dictionary(3, 2))
    >>> codedcam.load_dictionary(p).shape
    (18, 2, 3, 3)
    """
    return _n.load_dictionary(os.fspath(path))


def save_npy(path: PathLike, array: np.ndarray) -> None:
    """Writes an array (any numeric dtype, C-contiguous) as ``.npy``, byte-identical to ``numpy.save``,
    atomically (a temporary file renamed into place).

    >>> import tempfile, os.path
    >>> p = os.path.join(tempfile.mkdtemp(), "v.npy")
    >>> codedcam.save_npy(p, np.zeros((2, 3, 3), np.float32))
    >>> np.load(p).shape
    (2, 3, 3)
    """
    _n.save_npy(os.fspath(path), array)


def save_dictionary(path: PathLike, dictionary: np.ndarray) -> None:
    """Writes a dictionary ``(K, T, M, M)`` ``float32`` (its atoms checked to be unit-norm) as ``.npy``.

    >>> import tempfile, os.path
    >>> codedcam.save_dictionary(os.path.join(tempfile.mkdtemp(), "d.npy"), codedcam.haar_dictionary(2, 2))
    """
    _n.save_dictionary(os.fspath(path), dictionary)


def save_png(path: PathLike, image: np.ndarray, *, bits: int = 8) -> None:
    """Writes a grey PNG of an image ``(H, W)`` ``float32`` in ``[0, 1]`` (clipped), 8 or 16 bits.

    >>> import tempfile, os.path
    >>> codedcam.save_png(os.path.join(tempfile.mkdtemp(), "c.png"), np.ones((4, 4), np.float32))
    """
    _n.save_png(os.fspath(path), image, bits=bits)


def save_png_frames(path: PathLike, video: np.ndarray, *, bits: int = 8) -> None:
    """Writes a video ``(T, H, W)`` ``float32`` in ``[0, 1]`` (clipped) as a folder of grey PNG frames, or a
    colour video ``(T, H, W, 3)`` as RGB frames.

    >>> import tempfile, os.path
    >>> d = os.path.join(tempfile.mkdtemp(), "frames")
    >>> codedcam.save_png_frames(d, codedcam.render_scene("mix", 3, 8, 8))
    >>> len(os.listdir(d))
    3
    >>> codedcam.save_png_frames(d + "-rgb", codedcam.render_scene("mix", 3, 8, 8, colour=True))
    >>> codedcam.load_colour_video(d + "-rgb").shape
    (3, 8, 8, 3)
    """
    if np.ndim(video) == 4:
        _n.save_colour_png_frames(os.fspath(path), video, bits=bits)
    else:
        _n.save_png_frames(os.fspath(path), video, bits=bits)


def save_gif(path: PathLike, videos: Sequence[np.ndarray], *, delay_cs: int = 8) -> None:
    """Writes an animated grey GIF of one or more videos ``(T, H, W)`` ``float32`` side by side, or a colour
    GIF of colour videos ``(T, H, W, 3)``.

    >>> import tempfile, os.path
    >>> v = codedcam.render_scene("mix", 3, 8, 8)
    >>> codedcam.save_gif(os.path.join(tempfile.mkdtemp(), "v.gif"), [v, v])
    >>> c = codedcam.render_scene("mix", 3, 8, 8, colour=True)
    >>> codedcam.save_gif(os.path.join(tempfile.mkdtemp(), "c.gif"), [c, c])
    """
    videos = list(videos)
    if videos and all(np.ndim(v) == 4 for v in videos):
        _n.save_colour_gif(os.fspath(path), videos, delay_cs=delay_cs)
    else:
        _n.save_gif(os.fspath(path), videos, delay_cs=delay_cs)


STUDIES: List[str] = list(_n.STUDIES)
"""The studies :func:`study` runs, in the order of the paper's figures they reproduce."""


def study(name: str, videos: Sequence[PathLike] = (), *, quick: bool = False, config: Optional[PathLike] = None,
          var: Optional[str] = None, output: Optional[PathLike] = None) -> List[Dict[str, Any]]:
    """Runs one of the paper's studies (``codedcam study NAME``) and returns its rows.

    ``name`` is one of :data:`STUDIES`. The options are the CLI's: ``quick`` (the reduced version), ``config``
    (a configuration file, e.g. a previous run's ``config.toml``), ``videos`` (files or ``scene:NAME[:TxHxW]``
    specs; they replace the configuration's list, by default built-in scenes), ``var`` (the variable of the
    videos inside ``.mat`` files) and ``output`` (the study folder, ``-o DIR``: it gets the files the CLI writes
    there, ``results.csv``, ``results.md``, plots, montages and ``config.toml``; a study folder holding an
    unfinished run of the same configuration is resumed, a non-empty folder that is not a study folder is
    refused). Without ``output`` the study runs in a temporary folder that is removed afterwards.

    Returns a list of dicts, one per row of ``results.csv`` in its order, keyed by the CSV's columns in
    their order (``scene``, the cell's parameters, the metrics, ``seconds``); a column holds ``int`` where
    every value is a whole number, else ``float``, else ``str``. ``pandas.DataFrame(rows)`` makes a table of
    it. Bad names, configurations or videos raise ``ValueError``; files that cannot be read or written
    ``OSError``. The GIL is released while the study runs; Ctrl-C takes effect when it returns (a killed run
    with ``output`` resumes from its folder).

    >>> rows = codedcam.study("bump-length", ["scene:mix:9x32x32"], quick=True)
    >>> len(rows), list(rows[0])
    (8, ['scene', 'bump', 'sigma', 'psnr', 'ssim', 'rmse', 'seconds'])
    >>> rows[0]["scene"], rows[0]["bump"], rows[0]["psnr"] > 20
    ('scene:mix:9x32x32', 1, True)
    """
    return _n.study(name, [os.fspath(v) for v in videos], quick=quick,
                    config=None if config is None else os.fspath(config), var=var,
                    output=None if output is None else os.fspath(output))
