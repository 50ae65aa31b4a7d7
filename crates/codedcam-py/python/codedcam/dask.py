"""Long captures on a Dask cluster: lazy readers of coded-image stacks, a chunked reconstruction that equals
the in-process one bit for bit, chunk-by-chunk writers, and patch sampling for training spread over the
cluster.

A capture of N camera frames is a stack of N coded images ``(N, H, W)``, all taken through one mask
``(T, H, W)``. :func:`reconstruct` maps the in-process :func:`codedcam.reconstruct` over a Dask array of
the stack, chunked over coded images and (for OMP) over space, and returns the videos lazily as
``(N, T, H, W)`` (or ``(N*T, H, W)``): nothing has to fit in one machine's memory when the stack is read with
:func:`read_npy_stack` or :func:`read_coded_folder` and the result written with :func:`to_npy_folder` or
:func:`to_zarr`.

Exactness of spatial chunks (OMP): every spatial chunk is reconstructed from a tile reaching ``M - 1``
pixels into its neighbours (``map_overlap`` with ``depth = M - 1`` and ``boundary='none'``, so the image
border stays a border), with the whole image's patch grid (:func:`codedcam.reconstruct_tile`). That tile
holds every patch that covers the chunk, each patch is solved as in the whole image, and the library sums
overlapping estimates in an order fixed by the patch grid, so the chunk equals the whole-image estimate bit
for bit, for any stride. GAP-TV, P2C2 and the lattice baselines couple every pixel: for them only chunks of
whole images are accepted (``ValueError`` otherwise).

Example (in-process scheduler; the same code runs on a ``dask.distributed`` cluster):

>>> import numpy as np, dask.array as da, codedcam, codedcam.dask
>>> mask = codedcam.generate_mask("pixel-bump", 9, 48, 48, seed=1)
>>> frames = [codedcam.render_scene("mix", 9, 48, 48, seed=s) for s in range(4)]
>>> stack = np.stack([codedcam.simulate(f, mask=mask)["coded"] for f in frames])
>>> d = codedcam.dct_dictionary(7, 9)
>>> coded = da.from_array(stack, chunks=(2, 24, 24))            # 2 images x 2 x 2 spatial tiles per chunk
>>> videos = codedcam.dask.reconstruct(coded, mask, d)
>>> videos.shape, videos.chunksize
((4, 9, 48, 48), (2, 9, 24, 24))
>>> out = videos.compute(scheduler="sync")
>>> bool((out[3] == codedcam.reconstruct(stack[3], mask, d)).all())
True
"""

from __future__ import annotations

import glob
import math
import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import dask
import dask.array as da
import numpy as np

import codedcam
from . import _codedcam as _n

__all__ = [
    "reconstruct", "read_npy_stack", "read_coded_folder", "read_videos", "to_npy_folder", "to_zarr",
    "sample_patches", "train",
]

PathLike = Union[str, "os.PathLike[str]"]


def _check_mask(mask: Any) -> np.ndarray:
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"mask: expected a numpy.ndarray (T, H, W) of uint8 (binary 0/1) or float32 "
                        f"(measured, in [0, 1]), got {type(mask).__name__}")
    if mask.dtype not in (np.uint8, np.float32):
        raise TypeError(f"mask: expected dtype uint8 (binary 0/1) or float32 (measured, in [0, 1]), got "
                        f"{mask.dtype}; convert explicitly, e.g. mask.astype(numpy.uint8)")
    if mask.ndim != 3:
        raise ValueError(f"mask: expected a 3-D array (T, H, W), got shape {mask.shape}")
    return np.ascontiguousarray(mask)


def _ca(a: np.ndarray) -> np.ndarray:
    """The array itself when C-contiguous and aligned, else an aligned copy: arrays that reach a worker over
    the network may sit at any offset of a receive buffer."""
    return np.require(a, requirements="CA")


def _picklable(f: Any) -> Any:
    """Runs a task's native calls so that a Rust panic (pyo3's PanicException, which does not survive the trip
    back to the client) reaches it as a RuntimeError."""
    import functools

    @functools.wraps(f)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return f(*args, **kwargs)
        except BaseException as e:
            if type(e).__name__ == "PanicException":
                raise RuntimeError(f"codedcam panicked in a task: {e}") from None
            raise
    return run


@_picklable
def _block_task(block: np.ndarray, *, mask: np.ndarray, dictionary: Optional[np.ndarray],
                ychunks: Tuple[int, ...], xchunks: Tuple[int, ...], halo: int, image: Tuple[int, int],
                solver: str, options: Dict[str, Any], block_id: Tuple[int, ...]) -> np.ndarray:
    """Reconstructs the coded images of one overlapped block and returns their core ``(n, T, h, w)``;
    ``block_id`` is the output block's ``(n, t, y, x)`` index."""
    iy, ix = block_id[2], block_id[3]
    y0, x0 = sum(ychunks[:iy]), sum(xchunks[:ix])
    ch, cw = ychunks[iy], xchunks[ix]
    top = halo if iy > 0 else 0
    left = halo if ix > 0 else 0
    bottom = halo if iy < len(ychunks) - 1 else 0
    right = halo if ix < len(xchunks) - 1 else 0
    n, th, tw = block.shape
    if (th, tw) != (top + ch + bottom, left + cw + right):
        raise RuntimeError(f"block {block_id}: expected a tile of {top + ch + bottom} x {left + cw + right} "
                           f"pixels (halo {halo}), got {th} x {tw}")
    oy, ox = y0 - top, x0 - left
    whole = (th, tw) == tuple(image)
    tile_mask = _ca(mask if whole else mask[:, oy:oy + th, ox:ox + tw])
    dictionary = None if dictionary is None else _ca(dictionary)
    out = np.empty((n, mask.shape[0], ch, cw), np.float32)
    for i in range(n):
        coded = _ca(block[i])
        if whole:
            v = _n.reconstruct(coded, tile_mask, dictionary, solver=solver, **options)
        else:
            v = _n.reconstruct_tile(coded, tile_mask, (oy, ox), tuple(image), dictionary, solver=solver,
                                    **options)
        out[i] = v[:, top:top + ch, left:left + cw]
    return out


@_picklable
def _colour_task(block: np.ndarray, *, mask: np.ndarray, dictionary: Optional[np.ndarray], solver: str,
                 options: Dict[str, Any]) -> np.ndarray:
    """Reconstructs the whole colour coded images of one block: ``(n, T, H, W, 3)``."""
    mask, dictionary = _ca(mask), None if dictionary is None else _ca(dictionary)
    return np.stack([_n.reconstruct(_ca(c), mask, dictionary, solver=solver, **options) for c in block])


def reconstruct(coded: Any, mask: np.ndarray, dictionary: Optional[np.ndarray] = None, *, solver: str = "omp",
                layout: str = "stack", sparsity: int = codedcam._SPARSITY, tolerance: float = codedcam._TOLERANCE,
                stride: int = codedcam._STRIDE, iterations: Optional[int] = None,
                tv_weight: Optional[float] = None, tv_weight_final: Optional[float] = None,
                threads: Optional[int] = 1, clip: bool = codedcam._CLIP, temporal_weight: Optional[float] = None,
                preset: str = "fast", schedule: Optional[List[Tuple[float, int]]] = None,
                warm_start: str = "gap-tv", bayer: Optional[str] = None, colour_method: str = "joint", demosaic: str = "malvar",
                joint_iterations: Optional[int] = None, joint_weight: Optional[Tuple[float, float]] = None,
                chroma_factor: Optional[float] = None) -> da.Array:
    """Reconstructs every coded image of ``coded`` ``(N, H, W)`` ``float32`` (a Dask array, or a NumPy array
    taken as one chunk per image) through ``mask`` ``(T, H, W)``, lazily: a Dask array ``(N, T, H, W)``
    ``float32`` (``layout="stack"``) or ``(N*T, H, W)`` (``layout="flat"``, the videos one after the other),
    chunked like ``coded`` (plus a whole T axis).

    Image ``i`` of the result equals ``codedcam.reconstruct(coded[i], mask, dictionary, ...)`` bit for bit,
    whatever the chunks (see the module's documentation). Spatial chunks need ``solver="omp"`` and at least
    ``M - 1`` pixels per chunk; other solvers take chunks of whole images. ``dictionary`` ``(K, T, M, M)``
    defaults to the built-in one for T. The other parameters are those of :func:`codedcam.reconstruct`;
    ``threads`` is per task (default 1: the cluster's workers give the parallelism).

    With ``bayer`` (a colour capture, see :func:`codedcam.reconstruct`) the result is ``(N, T, H, W, 3)``
    (``layout="flat"``: ``(N*T, H, W, 3)``), chunks must hold whole images, and image ``i`` equals
    ``codedcam.reconstruct(coded[i], mask, dictionary, bayer=bayer, ...)``.

    >>> import dask.array as da
    >>> mask = codedcam.generate_mask("pixel-bump", 9, 32, 32, seed=1)
    >>> coded = da.zeros((3, 32, 32), dtype="float32", chunks=(1, 32, 32))
    >>> codedcam.dask.reconstruct(coded, mask, solver="gap-tv", layout="flat").shape
    (27, 32, 32)
    """
    if isinstance(coded, np.ndarray):
        if coded.ndim == 3:
            coded = da.from_array(coded, chunks=(1,) + coded.shape[1:])
        else:
            raise ValueError(f"coded: expected a 3-D stack (N, H, W), got shape {coded.shape}")
    if not isinstance(coded, da.Array):
        raise TypeError(f"coded: expected a dask.array.Array (N, H, W) of float32, got {type(coded).__name__}")
    if coded.dtype != np.float32:
        raise TypeError(f"coded: expected dtype float32, got {coded.dtype}; convert explicitly, e.g. "
                        f"coded.astype(numpy.float32)")
    if coded.ndim != 3:
        raise ValueError(f"coded: expected a 3-D stack (N, H, W) of coded images, got shape {coded.shape}")
    if layout not in ("stack", "flat"):
        raise ValueError(f"layout: expected 'stack' (N, T, H, W) or 'flat' (N*T, H, W), got {layout!r}")
    mask = _check_mask(mask)
    t, h, w = mask.shape
    if coded.shape[1:] != (h, w):
        raise ValueError(f"coded: the coded images are {coded.shape[1]} x {coded.shape[2]} but the mask is "
                         f"{mask.shape}: expected a stack (N, {h}, {w})")
    if solver not in codedcam.solvers():
        codedcam.check_tiling(solver)  # raises the library's message for an unknown name
    spatial = len(coded.chunks[1]) > 1 or len(coded.chunks[2]) > 1
    if bayer is not None and spatial:
        raise ValueError("bayer: a colour capture is reconstructed from whole images; chunk the coded images "
                         "along axis 0 only, e.g. coded.rechunk({1: -1, 2: -1})")
    if spatial:
        try:
            codedcam.check_tiling(solver)
        except ValueError as e:
            raise ValueError(f"{e}; chunk the coded images along axis 0 only, e.g. "
                             f"coded.rechunk({{1: -1, 2: -1}})") from None
    if solver in ("omp", "pnp-dict") or (solver == "desci" and warm_start == "omp"):
        dictionary = codedcam.builtin_dictionary(t) if dictionary is None else dictionary
        dictionary = codedcam.merge_dictionaries([dictionary])  # checks shape, dtype, unit norms
        if dictionary.shape[1] != t:
            raise ValueError(f"dictionary: its atoms have {dictionary.shape[1]} sub-frames but the mask has "
                             f"T = {t}")
        halo = dictionary.shape[2] - 1
    else:
        dictionary, halo = None, 0
    for axis, name in ((1, "rows"), (2, "columns")):
        chunks = coded.chunks[axis]
        if len(chunks) > 1 and min(chunks) < halo:
            raise ValueError(f"coded: spatial chunks of {min(chunks)} {name} are smaller than the halo of "
                             f"M - 1 = {halo} pixels; use larger chunks (chunks {chunks})")
    options: Dict[str, Any] = dict(sparsity=sparsity, tolerance=tolerance, stride=stride, threads=threads,
                                   clip=clip)
    if solver != "omp":  # whole images only (checked above): the iterative solvers' settings apply
        options.update(iterations=iterations, tv_weight=tv_weight, tv_weight_final=tv_weight_final,
                       temporal_weight=temporal_weight, preset=preset, schedule=schedule,
                       warm_start=warm_start)
    if bayer is not None:
        options.update(bayer=bayer, colour_method=colour_method, demosaic=demosaic,
                       joint_iterations=joint_iterations, joint_weight=joint_weight, chroma_factor=chroma_factor)
        out = coded.map_blocks(
            _colour_task, dtype=np.float32, new_axis=[1, 4],
            chunks=(coded.chunks[0], (t,), (h,), (w,), (3,)), meta=np.empty((0, 0, 0, 0, 0), np.float32),
            mask=dask.delayed(mask, pure=True), dictionary=dask.delayed(dictionary, pure=True), solver=solver,
            options=options,
        )
        return out.reshape((coded.shape[0] * t, h, w, 3)) if layout == "flat" else out
    out = da.map_overlap(
        _block_task, coded, depth={0: 0, 1: halo, 2: halo}, boundary="none", trim=False,
        allow_rechunk=False, dtype=np.float32, new_axis=[1],
        chunks=(coded.chunks[0], (t,), coded.chunks[1], coded.chunks[2]),
        meta=np.empty((0, 0, 0, 0), np.float32),
        mask=dask.delayed(mask, pure=True), dictionary=dask.delayed(dictionary, pure=True),
        ychunks=coded.chunks[1], xchunks=coded.chunks[2], halo=halo, image=(h, w), solver=solver,
        options=options,
    )
    if layout == "flat":
        out = out.reshape((coded.shape[0] * t, h, w))
    return out


def _npy_header(f: Any) -> Tuple[Tuple[int, ...], bool]:
    """Shape and Fortran flag of an open ``.npy`` file."""
    major, _ = np.lib.format.read_magic(f)
    read = np.lib.format.read_array_header_1_0 if major == 1 else np.lib.format.read_array_header_2_0
    shape, fortran, _ = read(f)
    return tuple(shape), fortran


def _read_npy_rows(path: str, start: int, stop: int) -> np.ndarray:
    a = np.load(path, mmap_mode="r")
    if a.ndim == 2:
        a = a[None]
    return np.ascontiguousarray(a[start:stop], dtype=np.float32)


def read_npy_stack(path: PathLike, *, images_per_chunk: int = 1) -> da.Array:
    """A ``.npy`` stack of coded images ``(N, H, W)`` as a lazy Dask array of ``float32`` (stored values
    cast, as the command line reads a stack), ``images_per_chunk`` images per chunk; each chunk is read
    (memory-mapped) by the task that needs it.

    >>> import tempfile, os.path
    >>> p = os.path.join(tempfile.mkdtemp(), "stack.npy")
    >>> np.save(p, np.ones((5, 8, 8), np.uint16))
    >>> s = codedcam.dask.read_npy_stack(p, images_per_chunk=2)
    >>> s.dtype, s.chunks[0], float(s.sum().compute())
    (dtype('float32'), (2, 2, 1), 320.0)
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        shape, fortran = _npy_header(f)
    if fortran:
        raise OSError(f"{path}: Fortran-order .npy files are not supported; save in C order")
    if len(shape) == 2:  # a single coded image
        return da.from_delayed(dask.delayed(_read_npy_rows, pure=True)(path, 0, 1), (1,) + tuple(shape),
                               np.float32)
    if len(shape) != 3:
        raise ValueError(f"{path}: a stack of coded images must be (N, H, W), this one has shape {shape}")
    n = shape[0]
    parts = []
    for start in range(0, n, images_per_chunk):
        stop = min(n, start + images_per_chunk)
        parts.append(da.from_delayed(dask.delayed(_read_npy_rows, pure=True)(path, start, stop),
                                     (stop - start,) + tuple(shape[1:]), np.float32))
    return da.concatenate(parts, axis=0)


def read_coded_folder(folder: PathLike, pattern: str = "*.npy", *, var: Optional[str] = None) -> da.Array:
    """The coded images in ``folder`` matching ``pattern`` (sorted by name; ``.npy``, ``.png``, ``.mat`` with
    ``var``), one image per file, as a lazy Dask array ``(N, H, W)`` ``float32``: each file is read by the task
    that needs it (the first one is read here for the size).

    >>> import tempfile, os.path
    >>> d = tempfile.mkdtemp()
    >>> for i in range(3): np.save(os.path.join(d, f"coded_{i}.npy"), np.full((4, 4), i, np.float32))
    >>> s = codedcam.dask.read_coded_folder(d)
    >>> s.shape, float(s[2, 0, 0].compute())
    ((3, 4, 4), 2.0)
    """
    files = sorted(glob.glob(os.path.join(os.fspath(folder), pattern)))
    if not files:
        raise FileNotFoundError(f"{os.fspath(folder)}: no file matches {pattern!r}")
    first = codedcam.load_coded(files[0], var)
    load = dask.delayed(codedcam.load_coded, pure=True)
    return da.stack([da.from_delayed(load(f, var), first.shape, np.float32) for f in files])


def read_videos(paths: Sequence[PathLike], *, var: Optional[str] = None) -> List[da.Array]:
    """Training videos from files (or ``scene:`` specs, see :func:`codedcam.load_video`) as lazy Dask arrays
    ``(T, H, W)`` ``float32``, each read by the task that needs it (``.npy`` sizes come from the header, other
    files are read once here for their size).

    >>> [v.shape for v in codedcam.dask.read_videos(["scene:mix:9x16x16:1"])]
    [(9, 16, 16)]
    """
    out = []
    load = dask.delayed(codedcam.load_video, pure=True)
    for p in paths:
        p = os.fspath(p)
        if p.endswith(".npy") and os.path.isfile(p):
            with open(p, "rb") as f:
                shape = _npy_header(f)[0]
        else:
            shape = codedcam.load_video(p, var).shape
        out.append(da.from_delayed(load(p, var), shape, np.float32))
    return out


class _NpyFolderTarget:
    """A ``da.store`` target writing each region of a ``(N, T, H, W)`` array into ``N`` ``.npy`` files."""

    def __init__(self, paths: List[str]):
        self.paths = paths

    def __setitem__(self, key: Tuple[slice, ...], value: np.ndarray) -> None:
        ns, rest = key[0], key[1:]
        for i, n in enumerate(range(*ns.indices(len(self.paths)))):
            mm = np.load(self.paths[n], mmap_mode="r+")
            mm[rest] = value[i]
            mm.flush()
            del mm


def to_npy_folder(videos: da.Array, folder: PathLike, *, prefix: str = "video_",
                  compute: bool = True) -> Union[List[str], Any]:
    """Writes the videos ``(N, T, H, W)`` of :func:`reconstruct` as one ``.npy`` per coded image
    (``prefix`` + 5-digit index), chunk by chunk: the files are created (as ``numpy.save`` would write them)
    and every task writes its chunk into them, so no video has to fit in memory. Returns the paths (or, with
    ``compute=False``, the delayed store to compute later).

    >>> import tempfile, dask.array as da
    >>> paths = codedcam.dask.to_npy_folder(da.zeros((2, 3, 4, 4), "float32", chunks=(1, 3, 2, 2)),
    ...                                      tempfile.mkdtemp())
    >>> [np.load(p).shape for p in paths]
    [(3, 4, 4), (3, 4, 4)]
    """
    if videos.ndim != 4:
        raise ValueError(f"videos: expected (N, T, H, W) (reconstruct's layout='stack'), got shape "
                         f"{videos.shape}")
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    paths = [os.path.join(folder, f"{prefix}{i:05d}.npy") for i in range(videos.shape[0])]
    for p in paths:
        np.lib.format.open_memmap(p, mode="w+", dtype=videos.dtype, shape=videos.shape[1:]).flush()
    stored = da.store(videos, _NpyFolderTarget(paths), lock=False, compute=compute)
    return paths if compute else stored


def to_zarr(videos: da.Array, url: str, **kwargs: Any) -> Any:
    """Writes the videos (any layout) to a Zarr array at ``url``, chunk by chunk (``dask.array.to_zarr``;
    needs the ``zarr`` package).

    >>> import tempfile, os.path, dask.array as da, zarr
    >>> p = os.path.join(tempfile.mkdtemp(), "v.zarr")
    >>> codedcam.dask.to_zarr(da.ones((2, 3, 4, 4), "float32", chunks=(1, 3, 4, 4)), p)
    >>> zarr.open(p, mode="r").shape
    (2, 3, 4, 4)
    """
    return videos.to_zarr(url, **kwargs)


@_picklable
def _evaluate(video: np.ndarray, index: int, t0: np.ndarray, y0: np.ndarray, x0: np.ndarray,
              transform: np.ndarray, frames: int, patch: int, min_variance: float) -> Tuple[np.ndarray, np.ndarray]:
    return _n.evaluate_draws(_ca(video), index, t0.tolist(), y0.tolist(), x0.tolist(),
                             transform.tolist(), frames=frames, patch=patch, min_variance=min_variance)


def sample_patches(videos: Sequence[Any], *, frames: int, patch: int = codedcam._PATCH,
                   samples: int = codedcam._SAMPLES, augment: bool = codedcam._AUGMENT,
                   min_variance: float = codedcam._MIN_VARIANCE, seed: int = 0, max_attempts_factor: int = 50,
                   batch: Optional[int] = None) -> np.ndarray:
    """:func:`codedcam.sample_patches` with the patches cut out on the cluster, where each video lives: the
    same ``(P, T*M*M)`` ``float32`` array, bit for bit. ``videos`` are Dask arrays ``(T, H, W)`` ``float32``
    (e.g. from :func:`read_videos`) or NumPy arrays.

    The sampler's random draws depend only on the videos' shapes and the seed, so they are made here, sent
    to the videos in batches (``batch`` draws, default ``1.25 * samples``), tested there for flatness and
    transformed, and merged back in draw order.

    >>> vs = [codedcam.render_scene("mix", 9, 24, 24, seed=s) for s in (1, 2)]
    >>> x = codedcam.dask.sample_patches([da.from_array(v) for v in vs], frames=9, samples=300, seed=3)
    >>> bool((x == codedcam.sample_patches(vs, frames=9, samples=300, seed=3)).all())
    True
    """
    videos = [v if isinstance(v, da.Array) else da.from_array(np.asarray(v)) for v in videos]
    for i, v in enumerate(videos):
        if v.dtype != np.float32 or v.ndim != 3:
            raise TypeError(f"videos[{i}]: expected a (T, H, W) float32 array, got {v.ndim}-D {v.dtype}")
    shapes = [tuple(int(s) for s in v.shape) for v in videos]
    kw = dict(frames=frames, patch=patch, samples=samples, augment=augment, min_variance=min_variance, seed=seed)
    max_attempts = samples * max_attempts_factor
    done = 0
    found = 0
    parts: List[Tuple[np.ndarray, np.ndarray]] = []
    count = batch or math.ceil(samples * 1.25)
    while found < samples:
        if done >= max_attempts:
            _n.sampling_shortfall(found, done, samples=samples, min_variance=min_variance)
        count = min(count, max_attempts - done)
        draws = _n.patch_draws(shapes, start=done, count=count, **kw)
        tasks, attempts = [], []
        for vi in np.unique(draws["video"]):
            sel = np.flatnonzero(draws["video"] == vi)
            tasks.append(dask.delayed(_evaluate, pure=True)(
                videos[vi], int(vi), draws["t0"][sel], draws["y0"][sel], draws["x0"][sel],
                draws["transform"][sel], frames, patch, min_variance))
            attempts.append(done + sel)
        for att, (ok, rows) in zip(attempts, dask.compute(*tasks)):
            parts.append((att[ok], rows))
            found += int(ok.sum())
        done += count
        rate = max(found / done, 1e-3)
        count = max(1000, math.ceil((samples - found) / rate * 1.1))
    order = np.concatenate([a for a, _ in parts])
    rows = np.concatenate([r for _, r in parts], axis=0)
    first = np.argsort(order, kind="stable")[:samples]
    return np.ascontiguousarray(rows[first])


def train(videos: Sequence[Any], *, frames: int, atoms: int, patch: int = codedcam._PATCH,
          sparsity: Optional[int] = None, tolerance: Optional[float] = None, max_atoms: Optional[int] = None,
          iterations: int = codedcam._TRAIN_ITERATIONS, samples: int = codedcam._SAMPLES,
          augment: bool = codedcam._AUGMENT, min_variance: float = codedcam._MIN_VARIANCE, init: str = "data",
          seed: int = 0, callback: Any = None) -> np.ndarray:
    """:func:`codedcam.train` with the patches sampled on the cluster (:func:`sample_patches`) and K-SVD run
    here: the same dictionary ``(K, T, M, M)``, bit for bit, as ``codedcam train`` on the same videos.

    >>> vs = [da.from_array(codedcam.render_scene("mix", 9, 24, 24))]
    >>> codedcam.dask.train(vs, frames=2, patch=3, atoms=16, samples=300, iterations=1).shape
    (16, 2, 3, 3)
    """
    x = sample_patches(videos, frames=frames, patch=patch, samples=samples, augment=augment,
                       min_variance=min_variance, seed=seed)
    return codedcam.train_patches(x, frames=frames, atoms=atoms, patch=patch, sparsity=sparsity,
                                  tolerance=tolerance, max_atoms=max_atoms, iterations=iterations, init=init,
                                  seed=seed, callback=callback)
