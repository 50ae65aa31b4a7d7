//! The native module `codedcam._codedcam` behind the Python package `codedcam` (see `python/codedcam/`).
//!
//! Every function calls the same library functions, with the same defaults, as the command-line tool, so
//! the same inputs and seeds give the same arrays as the CLI's files. Conventions:
//!
//! * arrays in and out are NumPy arrays in the files' layout: videos and masks `(T, H, W)`, coded images
//!   `(H, W)`, dictionaries `(K, T, M, M)`; video and coded images `float32`, binary masks `uint8` (measured
//!   masks `float32`);
//! * an argument of another type or dtype raises `TypeError`, of the wrong number of dimensions or not
//!   C-contiguous `ValueError`, each naming the argument and what was expected; nothing is converted
//!   silently;
//! * the library's errors (shapes, parameters, non-finite values, infeasible requests) raise `ValueError`
//!   with the library's message, file errors `OSError` (`FileNotFoundError`, `PermissionError`, ... where the
//!   system says so) with codedcam-io's message, which starts with the path;
//! * the GIL is released during every heavy call.

use codedcam::dict::learn::LearnSpec;
use codedcam::dict::{self, Dictionary};
use codedcam::sensing::{Mask, MaskSource, NoiseUnit, Sensor};
use codedcam::shutter::{ShutterKind, ShutterSpec};
use codedcam::solve::method::{self, Solver, SolverOptions};
use codedcam::solve::patch_sparse::Tile;
use ndarray::{Array2, ArrayView2, ArrayView3, Dimension};
use numpy::{
    dtype, Element, IntoPyArray, PyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::ops::ControlFlow;
use std::path::PathBuf;

// ---------------------------------------------------------------------------------------------------------
// Errors

/// A library error as `ValueError`, with the library's message.
fn lib_err(e: codedcam::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A file error as `OSError` with codedcam-io's message; with an errno where the system gave a reason, so
/// that Python raises the matching subclass (`FileNotFoundError`, ...).
fn io_err(e: codedcam_io::Error) -> PyErr {
    let errno = match &e {
        codedcam_io::Error::Io { source, .. } => source.raw_os_error().or(match source.kind() {
            std::io::ErrorKind::NotFound => Some(2),
            std::io::ErrorKind::PermissionDenied => Some(13),
            std::io::ErrorKind::AlreadyExists => Some(17),
            std::io::ErrorKind::NotADirectory => Some(20),
            std::io::ErrorKind::IsADirectory => Some(21),
            _ => None,
        }),
        _ => None,
    };
    match errno {
        Some(n) => PyOSError::new_err((n, e.to_string())),
        None => PyOSError::new_err(e.to_string()),
    }
}

trait Lib<T> {
    fn lib(self) -> PyResult<T>;
}

impl<T> Lib<T> for codedcam::Result<T> {
    fn lib(self) -> PyResult<T> {
        self.map_err(lib_err)
    }
}

trait Io<T> {
    fn io(self) -> PyResult<T>;
}

impl<T> Io<T> for codedcam_io::Result<T> {
    fn io(self) -> PyResult<T> {
        self.map_err(io_err)
    }
}

// ---------------------------------------------------------------------------------------------------------
// Arrays in

fn dtype_name(a: &Bound<'_, PyUntypedArray>) -> String {
    a.dtype()
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "?".into())
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// The argument as an untyped array of `ndim` dimensions, C-contiguous; `layout` names the axes
/// (`"(T, H, W)"`) and `dtypes` the accepted dtypes, for the messages.
fn untyped<'a, 'py>(
    obj: &'a Bound<'py, PyAny>,
    name: &str,
    ndim: usize,
    layout: &str,
    dtypes: &str,
) -> PyResult<&'a Bound<'py, PyUntypedArray>> {
    let a = obj.cast::<PyUntypedArray>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{name}: expected a numpy.ndarray {layout} of {dtypes}, got {}",
            type_name(obj)
        ))
    })?;
    if a.ndim() != ndim {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a {ndim}-D array {layout}, got shape {}",
            codedcam::video::fmt_shape(a.shape())
        )));
    }
    if !a.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a C-contiguous (row-major) array, got strides {:?}; pass \
             numpy.ascontiguousarray({name})",
            a.strides()
        )));
    }
    if !a.is_aligned() {
        return Err(PyValueError::new_err(format!(
            "{name}: expected an aligned array, got one whose data is not aligned to its dtype (e.g. read \
             from a byte buffer); pass numpy.require({name}, requirements=\"CA\")"
        )));
    }
    Ok(a)
}

/// Whether the array's dtype is `T` (native byte order).
fn is<T: Element>(a: &Bound<'_, PyUntypedArray>) -> bool {
    a.dtype().is_equiv_to(&dtype::<T>(a.py()))
}

/// The argument as a read-only array of `T` with `D` dimensions (see [`untyped`]).
fn array<'py, T: Element, D: Dimension>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    layout: &str,
) -> PyResult<numpy::PyReadonlyArray<'py, T, D>> {
    let tname = std::any::type_name::<T>();
    let np = match tname {
        "f32" => "float32",
        "u8" => "uint8",
        other => other,
    };
    let ndim = D::NDIM.expect("fixed dimensions");
    let a = untyped(obj, name, ndim, layout, np)?;
    if !is::<T>(a) {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected dtype {np}, got {}; convert explicitly, e.g. {name}.astype(numpy.{np})",
            dtype_name(a)
        )));
    }
    Ok(a.cast::<PyArray<T, D>>()?.readonly())
}

/// A mask argument: `uint8` 0/1 (binary) or `float32` (binary when every value is 0 or 1, otherwise
/// measured, in [0, 1]) — the command line's reading of a mask file.
fn mask_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Mask> {
    let dtypes = "uint8 (binary 0/1) or float32 (measured, in [0, 1])";
    let a = untyped(obj, name, 3, "(T, H, W)", dtypes)?;
    if is::<u8>(a) {
        let m = a.cast::<numpy::PyArray3<u8>>()?.readonly();
        let m = m.as_array().to_owned();
        if m.iter().any(|&v| v > 1) {
            return Err(lib_err(
                codedcam::sensing::CodedExposure::from_binary(&m).expect_err("a value above 1"),
            ));
        }
        Ok(Mask::Binary(m))
    } else if is::<f32>(a) {
        let m = a.cast::<numpy::PyArray3<f32>>()?.readonly();
        Mask::classify(m.as_array().to_owned()).lib()
    } else {
        Err(PyTypeError::new_err(format!(
            "{name}: expected dtype {dtypes}, got {}; convert explicitly, e.g. {name}.astype(numpy.uint8)",
            dtype_name(a)
        )))
    }
}

/// A dictionary argument `(K, T, M, M)` float32 with unit-norm atoms.
fn dict_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Dictionary> {
    let a = array::<f32, ndarray::Ix4>(obj, name, "(K, T, M, M)")?;
    Dictionary::from_array4(a.as_array().to_owned()).lib()
}

/// The dictionary argument, or the built-in one for `frames` sub-frames.
fn dict_or_builtin(obj: Option<&Bound<'_, PyAny>>, frames: usize) -> PyResult<Dictionary> {
    match obj {
        Some(o) if !o.is_none() => dict_arg(o, "dictionary"),
        _ => builtin(frames),
    }
}

/// The built-in dictionary for `frames`; `ValueError` (listing the shipped ones) when there is none.
fn builtin(frames: usize) -> PyResult<Dictionary> {
    codedcam_io::builtin::dictionary(frames).map_err(|e| PyValueError::new_err(e.to_string()))
}

fn video_list<'py>(videos: &Bound<'py, PyAny>) -> PyResult<Vec<numpy::PyReadonlyArray3<'py, f32>>> {
    let list: Vec<Bound<'py, PyAny>> = videos.try_iter()?.collect::<PyResult<_>>()?;
    list.iter()
        .enumerate()
        .map(|(i, v)| array::<f32, ndarray::Ix3>(v, &format!("videos[{i}]"), "(T, H, W)"))
        .collect()
}

fn parse<T: std::str::FromStr<Err = codedcam::Error>>(s: &str) -> PyResult<T> {
    s.parse::<T>().lib()
}

fn unit(s: &str) -> PyResult<NoiseUnit> {
    match s {
        "fullscale" => Ok(NoiseUnit::FullScale),
        "grey8" => Ok(NoiseUnit::Grey8),
        _ => Err(PyValueError::new_err(format!(
            "read_noise_unit: expected 'fullscale' or 'grey8', got '{s}'"
        ))),
    }
}

// ---------------------------------------------------------------------------------------------------------
// Values out

fn json_to_py(py: Python<'_>, v: &serde_json::Value) -> PyResult<Py<PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None(),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any().unbind(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any().unbind(),
            (_, Some(u)) => u.into_pyobject(py)?.into_any().unbind(),
            _ => n
                .as_f64()
                .unwrap_or(f64::NAN)
                .into_pyobject(py)?
                .into_any()
                .unbind(),
        },
        Value::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Array(a) => {
            let items: Vec<Py<PyAny>> = a
                .iter()
                .map(|x| json_to_py(py, x))
                .collect::<PyResult<_>>()?;
            PyList::new(py, items)?.into_any().unbind()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any().unbind()
        }
    })
}

fn to_py<S: serde::Serialize>(py: Python<'_>, v: &S) -> PyResult<Py<PyAny>> {
    let value = serde_json::to_value(v).map_err(|e| PyValueError::new_err(e.to_string()))?;
    json_to_py(py, &value)
}

fn mask_out<'py>(py: Python<'py>, m: Mask) -> Py<PyAny> {
    match m {
        Mask::Binary(m) => m.into_pyarray(py).into_any().unbind(),
        Mask::Real(m) => m.into_pyarray(py).into_any().unbind(),
    }
}

fn io_array_out(py: Python<'_>, a: codedcam_io::Array) -> Py<PyAny> {
    use codedcam_io::Array as A;
    match a {
        A::U8(a) => a.into_pyarray(py).into_any().unbind(),
        A::U16(a) => a.into_pyarray(py).into_any().unbind(),
        A::U32(a) => a.into_pyarray(py).into_any().unbind(),
        A::U64(a) => a.into_pyarray(py).into_any().unbind(),
        A::I8(a) => a.into_pyarray(py).into_any().unbind(),
        A::I16(a) => a.into_pyarray(py).into_any().unbind(),
        A::I32(a) => a.into_pyarray(py).into_any().unbind(),
        A::I64(a) => a.into_pyarray(py).into_any().unbind(),
        A::F32(a) => a.into_pyarray(py).into_any().unbind(),
        A::F64(a) => a.into_pyarray(py).into_any().unbind(),
    }
}

// ---------------------------------------------------------------------------------------------------------
// Masks and scenes

/// The names of every shutter kind (the paper's six, then the baselines' thin-out and bernoulli).
#[pyfunction]
fn shutter_kinds() -> Vec<&'static str> {
    ShutterKind::EVERY.iter().map(|k| k.name()).collect()
}

/// A binary shutter mask (T, H, W) uint8 of one sampling function (`codedcam mask generate`).
#[pyfunction]
#[pyo3(signature = (kind, frames, height, width, *, bump=None, patch=codedcam::shutter::DEFAULT_PATCH, order=None, seed=0))]
#[allow(clippy::too_many_arguments)]
fn generate_mask(
    py: Python<'_>,
    kind: &str,
    frames: usize,
    height: usize,
    width: usize,
    bump: Option<usize>,
    patch: usize,
    order: Option<usize>,
    seed: u64,
) -> PyResult<Py<PyAny>> {
    let spec = ShutterSpec {
        kind: parse(kind)?,
        frames,
        bump,
        patch: Some(patch),
        order,
    };
    let m = py.detach(|| spec.generate(height, width, seed)).lib()?;
    Ok(m.into_pyarray(py).into_any().unbind())
}

/// Checks a mask against the sensor's constraints (`codedcam mask check --json`): a dict with the keys
/// shape, patch, binary, single_bump, uniform_bump_length, coverage and all_hold. A mask the loaders refuse
/// (NaN, values outside [0, 1]) is a ValueError, as it is the CLI's exit code 2; a measured mask in [0, 1]
/// is reported (not binary).
#[pyfunction]
#[pyo3(signature = (mask, *, bump=None, patch=codedcam::shutter::DEFAULT_PATCH))]
fn check_mask(
    py: Python<'_>,
    mask: &Bound<'_, PyAny>,
    bump: Option<usize>,
    patch: usize,
) -> PyResult<Py<PyAny>> {
    // Values the loaders read (0/1, or measured in [0, 1]: a 0.5 is reported as not binary); a 2 or a NaN is
    // refused, as by the CLI.
    let dtypes = "uint8 or float32";
    let a = untyped(mask, "mask", 3, "(T, H, W)", dtypes)?;
    let values = if is::<u8>(a) {
        a.cast::<numpy::PyArray3<u8>>()?
            .readonly()
            .as_array()
            .mapv(f32::from)
    } else if is::<f32>(a) {
        a.cast::<numpy::PyArray3<f32>>()?
            .readonly()
            .as_array()
            .to_owned()
    } else {
        return Err(PyTypeError::new_err(format!(
            "mask: expected dtype {dtypes}, got {}; convert explicitly, e.g. mask.astype(numpy.uint8)",
            dtype_name(a)
        )));
    };
    if values.is_empty() {
        return Err(PyValueError::new_err("mask: the mask is empty"));
    }
    codedcam::sensing::Mask::classify(values.clone()).lib()?;
    let report = py.detach(|| codedcam::shutter::check_f32(values.view(), bump, Some(patch)));
    let out = to_py(py, &report)?;
    out.bind(py).set_item("all_hold", report.all_hold())?;
    Ok(out)
}

/// The names of the built-in synthetic scenes.
#[pyfunction]
fn scene_names() -> Vec<&'static str> {
    codedcam::scene::SceneKind::ALL
        .iter()
        .map(|k| k.name())
        .collect()
}

/// A built-in synthetic scene (T, H, W) float32 in [0, 1] (`codedcam scene`).
#[pyfunction]
#[pyo3(signature = (name, frames=codedcam_io::inputs::SCENE_DEFAULT.0, height=codedcam_io::inputs::SCENE_DEFAULT.1, width=codedcam_io::inputs::SCENE_DEFAULT.2, *, seed=0, colour=false))]
fn render_scene(
    py: Python<'_>,
    name: &str,
    frames: usize,
    height: usize,
    width: usize,
    seed: u64,
    colour: bool,
) -> PyResult<Py<PyAny>> {
    let kind: codedcam::scene::SceneKind = parse(name)?;
    if colour {
        let v = py
            .detach(|| codedcam::scene::render_colour(kind, seed, frames, height, width))
            .lib()?;
        return Ok(v.into_pyarray(py).into_any().unbind());
    }
    let v = py
        .detach(|| codedcam::scene::render(kind, seed, frames, height, width))
        .lib()?;
    Ok(v.into_pyarray(py).into_any().unbind())
}

// ---------------------------------------------------------------------------------------------------------
// Simulation

/// Simulates a coded-exposure capture (`codedcam simulate`); returns a dict with coded (H, W) float32,
/// mask (T, H, W), truth (T, H, W) float32, full_scale and adc_saturated_pixels.
#[pyfunction]
#[pyo3(signature = (video, *, mask=None, shutter=None, frames=None, start=0, bump=None, patch=codedcam::shutter::DEFAULT_PATCH, order=None, seed=0, read_noise=0.0, read_noise_unit="fullscale", photons=None, bits=None, bayer=None))]
#[allow(clippy::too_many_arguments)]
fn simulate(
    py: Python<'_>,
    video: &Bound<'_, PyAny>,
    mask: Option<&Bound<'_, PyAny>>,
    shutter: Option<&str>,
    frames: Option<usize>,
    start: usize,
    bump: Option<usize>,
    patch: usize,
    order: Option<usize>,
    seed: u64,
    read_noise: f64,
    read_noise_unit: &str,
    photons: Option<f64>,
    bits: Option<u32>,
    bayer: Option<&str>,
) -> PyResult<Py<PyAny>> {
    let bayer: Option<codedcam::colour::Bayer> = bayer.map(parse).transpose()?;
    let source = match (mask.filter(|m| !m.is_none()), shutter) {
        (Some(_), Some(_)) => {
            return Err(PyValueError::new_err(
                "give either mask or shutter, not both",
            ))
        }
        (Some(m), None) => MaskSource::Given(mask_arg(m, "mask")?),
        (None, Some(kind)) => MaskSource::Shutter {
            kind: parse(kind)?,
            bump,
            patch: Some(patch),
            order,
            seed,
        },
        (None, None) => {
            return Err(PyValueError::new_err(
                "give a mask (T, H, W) or a shutter kind (shutter='pixel-bump', ...)",
            ))
        }
    };
    let sensor = Sensor::simulated(read_noise, unit(read_noise_unit)?, photons, bits, seed);
    let d = PyDict::new(py);
    let capture = if let Some(bayer) = bayer {
        let v = array::<f32, ndarray::Ix4>(video, "video", "(T, H, W, 3) with bayer")?;
        let view = v.as_array();
        let sim = py
            .detach(|| codedcam::colour::simulate(view, bayer, &source, frames, start, &sensor))
            .lib()?;
        d.set_item("mask", mask_out(py, sim.mask))?;
        d.set_item("truth", sim.truth.into_pyarray(py))?;
        sim.capture
    } else {
        if let Ok(a) = video.getattr("ndim").and_then(|n| n.extract::<usize>())
            && a == 4
        {
            return Err(PyValueError::new_err(
                "video: a colour video (T, H, W, 3) is captured through a Bayer pattern: give bayer='rggb' (or bggr, grbg, gbrg)",
            ));
        }
        let v = array::<f32, ndarray::Ix3>(video, "video", "(T, H, W)")?;
        let view = v.as_array();
        let sim = py
            .detach(|| codedcam::sensing::simulate(view, &source, frames, start, &sensor))
            .lib()?;
        d.set_item("mask", mask_out(py, sim.mask))?;
        d.set_item("truth", sim.truth.into_pyarray(py))?;
        sim.capture
    };
    d.set_item("coded", capture.coded.into_pyarray(py))?;
    d.set_item("full_scale", capture.full_scale)?;
    d.set_item("adc_saturated_pixels", capture.saturated)?;
    Ok(d.into_any().unbind())
}

// ---------------------------------------------------------------------------------------------------------
// Reconstruction

#[allow(clippy::too_many_arguments)]
fn options(
    sparsity: usize,
    tolerance: f32,
    stride: usize,
    iterations: Option<usize>,
    tv_weight: Option<f32>,
    tv_weight_final: Option<f32>,
    threads: Option<usize>,
    clip: bool,
) -> SolverOptions {
    SolverOptions {
        omp: codedcam::solve::OmpSettings {
            sparsity,
            tolerance,
            stride,
        },
        iterations,
        tv_weight,
        tv_weight_final,
        threads,
        clip,
        ..SolverOptions::default()
    }
}

#[allow(clippy::too_many_arguments)]
fn run_reconstruct(
    py: Python<'_>,
    coded: &Bound<'_, PyAny>,
    mask: &Bound<'_, PyAny>,
    dictionary: Option<&Bound<'_, PyAny>>,
    solver: &str,
    opts: SolverOptions,
    tile: Option<Tile>,
    colour: Option<codedcam::colour::ColourOptions>,
) -> PyResult<Py<PyAny>> {
    let solver: Solver = parse(solver)?;
    let c = array::<f32, ndarray::Ix2>(coded, "coded", "(H, W)")?;
    let m = mask_arg(mask, "mask")?;
    let (t, h, w) = m.dim();
    if c.shape() != [h, w] {
        return Err(PyValueError::new_err(format!(
            "coded: the coded image is {} but the mask is {}: expected a coded image of ({h}, {w})",
            codedcam::video::fmt_shape(c.shape()),
            codedcam::video::fmt_shape(&[t, h, w])
        )));
    }
    opts.validate(solver).lib()?;
    if tile.is_some() {
        method::check_tiling(solver).lib()?;
    }
    if dictionary.is_some() && !opts.needs_dictionary(solver) {
        return Err(PyValueError::new_err(format!(
            "dictionary: solver '{solver}' does not use a dictionary (it applies to omp and pnp-dict, and to desci \
             with warm_start='omp')"
        )));
    }
    let d = if opts.needs_dictionary(solver) {
        Some(dict_or_builtin(dictionary, t)?)
    } else {
        None
    };
    let view: ArrayView2<'_, f32> = c.as_array();
    if let Some(colour) = colour {
        let (video, _) = py
            .detach(|| {
                codedcam::colour::reconstruct(&colour, solver, &m, view, d.as_ref(), &opts, None)
            })
            .lib()?;
        return Ok(video.into_pyarray(py).into_any().unbind());
    }
    let (video, _) = py
        .detach(|| method::reconstruct(solver, &m, view, d.as_ref(), &opts, tile.as_ref(), None))
        .lib()?;
    Ok(video.into_pyarray(py).into_any().unbind())
}

/// The video (T, H, W) float32 from one coded image (H, W) and its mask (`codedcam reconstruct`).
#[pyfunction]
#[pyo3(signature = (coded, mask, dictionary=None, *, solver="omp", sparsity=10, tolerance=1e-3, stride=1, iterations=None, tv_weight=None, tv_weight_final=None, threads=None, clip=true, temporal_weight=None, preset="fast", schedule=None, warm_start="gap-tv", bayer=None, colour_method="joint", demosaic="malvar", joint_iterations=None, joint_weight=None, chroma_factor=None))]
#[allow(clippy::too_many_arguments)]
fn reconstruct(
    py: Python<'_>,
    coded: &Bound<'_, PyAny>,
    mask: &Bound<'_, PyAny>,
    dictionary: Option<&Bound<'_, PyAny>>,
    solver: &str,
    sparsity: usize,
    tolerance: f32,
    stride: usize,
    iterations: Option<usize>,
    tv_weight: Option<f32>,
    tv_weight_final: Option<f32>,
    threads: Option<usize>,
    clip: bool,
    temporal_weight: Option<f32>,
    preset: &str,
    schedule: Option<Vec<(f32, usize)>>,
    warm_start: &str,
    bayer: Option<&str>,
    colour_method: &str,
    demosaic: &str,
    joint_iterations: Option<usize>,
    joint_weight: Option<(f32, f32)>,
    chroma_factor: Option<f32>,
) -> PyResult<Py<PyAny>> {
    let colour = match bayer {
        Some(b) => {
            let method: codedcam::colour::ColourMethod = parse(colour_method)?;
            let given =
                joint_iterations.is_some() || joint_weight.is_some() || chroma_factor.is_some();
            if given && method != codedcam::colour::ColourMethod::Joint {
                return Err(PyValueError::new_err(format!(
                    "joint_iterations, joint_weight and chroma_factor apply to colour_method='joint' only \
                     (got '{method}')"
                )));
            }
            let joint = codedcam::colour::JointParams::with_overrides(
                joint_iterations,
                joint_weight,
                chroma_factor,
            )
            .map_err(|e| PyValueError::new_err(format!("colour_method='joint': {e}")))?;
            Some(codedcam::colour::ColourOptions {
                bayer: parse(b)?,
                method,
                demosaic: parse(demosaic)?,
                joint,
            })
        }
        None => None,
    };
    let opts = SolverOptions {
        temporal_weight,
        preset: parse(preset)?,
        schedule,
        warm_start: parse(warm_start)?,
        ..options(
            sparsity,
            tolerance,
            stride,
            iterations,
            tv_weight,
            tv_weight_final,
            threads,
            clip,
        )
    };
    run_reconstruct(py, coded, mask, dictionary, solver, opts, None, colour)
}

/// One tile of a larger coded image: `coded` (h, w) and `mask` (T, h, w) are the tile's part of the whole
/// image of size `image` = (H, W), starting at `origin` = (y, x). Over the tile's core (M - 1 pixels in
/// from every tile edge that is not an image edge) the result equals the whole image's `reconstruct`.
#[pyfunction]
#[pyo3(signature = (coded, mask, origin, image, dictionary=None, *, solver="omp", sparsity=10, tolerance=1e-3, stride=1, threads=None, clip=true))]
#[allow(clippy::too_many_arguments)]
fn reconstruct_tile(
    py: Python<'_>,
    coded: &Bound<'_, PyAny>,
    mask: &Bound<'_, PyAny>,
    origin: (usize, usize),
    image: (usize, usize),
    dictionary: Option<&Bound<'_, PyAny>>,
    solver: &str,
    sparsity: usize,
    tolerance: f32,
    stride: usize,
    threads: Option<usize>,
    clip: bool,
) -> PyResult<Py<PyAny>> {
    let opts = options(sparsity, tolerance, stride, None, None, None, threads, clip);
    let tile = Tile { origin, image };
    run_reconstruct(py, coded, mask, dictionary, solver, opts, Some(tile), None)
}

/// The optional file formats this extension was built with: "hdf5" (MATLAB v7.3), "ffmpeg" (video files).
#[pyfunction]
fn features() -> Vec<&'static str> {
    let mut f = vec![];
    if cfg!(feature = "hdf5") {
        f.push("hdf5");
    }
    if cfg!(feature = "ffmpeg") {
        f.push("ffmpeg");
    }
    f
}

/// The solver names.
#[pyfunction]
fn solvers() -> Vec<&'static str> {
    Solver::ALL.iter().map(|s| s.name()).collect()
}

/// Raises ValueError unless `solver` reconstructs a tile exactly as the whole image (only omp).
#[pyfunction]
fn check_tiling(solver: &str) -> PyResult<()> {
    method::check_tiling(parse(solver)?).lib()
}

// ---------------------------------------------------------------------------------------------------------
// Dictionaries

/// An analytic dictionary (K, T, M, M) float32 (`codedcam dict dct|haar|random`).
#[pyfunction]
#[pyo3(signature = (kind, patch, frames, *, atoms=None, seed=0))]
fn analytic_dictionary(
    py: Python<'_>,
    kind: &str,
    patch: usize,
    frames: usize,
    atoms: Option<usize>,
    seed: u64,
) -> PyResult<Py<PyAny>> {
    let kind: dict::Analytic = parse(kind)?;
    let d = py
        .detach(|| dict::analytic(kind, frames, patch, atoms, seed))
        .lib()?;
    Ok(d.to_array4().into_pyarray(py).into_any().unbind())
}

/// The built-in dictionary for `frames` sub-frames (shipped, or resampled from the nearest shipped one),
/// (K, T, M, M) float32 (`codedcam dict builtin`).
#[pyfunction]
fn builtin_dictionary(py: Python<'_>, frames: usize) -> PyResult<Py<PyAny>> {
    let d = py.detach(|| builtin(frames))?;
    Ok(d.to_array4().into_pyarray(py).into_any().unbind())
}

/// The shipped dictionaries: a list of dicts with frames, patch, atoms and description.
#[pyfunction]
fn builtin_dictionaries(py: Python<'_>) -> PyResult<Py<PyAny>> {
    let list = PyList::empty(py);
    for b in codedcam_io::builtin::list() {
        let d = PyDict::new(py);
        d.set_item("frames", b.frames)?;
        d.set_item("patch", b.patch)?;
        d.set_item("atoms", b.atoms)?;
        d.set_item("description", b.description)?;
        list.append(d)?;
    }
    Ok(list.into_any().unbind())
}

/// Concatenates dictionaries of the same T and M (`codedcam dict merge`).
#[pyfunction]
fn merge_dictionaries(py: Python<'_>, dictionaries: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let ds: Vec<Dictionary> = dictionaries
        .try_iter()?
        .enumerate()
        .map(|(i, d)| dict_arg(&d?, &format!("dictionaries[{i}]")))
        .collect::<PyResult<_>>()?;
    let d = py.detach(|| dict::ksvd::merge(&ds)).lib()?;
    Ok(d.to_array4().into_pyarray(py).into_any().unbind())
}

// ---------------------------------------------------------------------------------------------------------
// Training

#[allow(clippy::too_many_arguments)]
fn learn_spec(
    frames: usize,
    atoms: usize,
    patch: usize,
    sparsity: Option<usize>,
    tolerance: Option<f32>,
    max_atoms: Option<usize>,
    iterations: usize,
    samples: usize,
    augment: bool,
    min_variance: f32,
    init: &str,
    seed: u64,
) -> PyResult<LearnSpec> {
    let init = match init {
        "data" => dict::ksvd::KsvdInit::Data,
        "dct" => dict::ksvd::KsvdInit::OvercompleteDct,
        _ => {
            return Err(PyValueError::new_err(format!(
                "init: expected 'data' or 'dct', got '{init}'"
            )))
        }
    };
    Ok(LearnSpec {
        patch,
        sparsity,
        tolerance,
        max_atoms,
        iterations,
        samples,
        augment,
        min_variance,
        init,
        seed,
        ..LearnSpec::new(frames, atoms)
    })
}

/// Samples training patches (P, T*M*M) float32 from videos, as `codedcam train` does before K-SVD.
#[pyfunction]
#[pyo3(signature = (videos, *, frames, patch=7, samples=100_000, augment=false, min_variance=1e-4, seed=0))]
#[allow(clippy::too_many_arguments)]
fn sample_patches(
    py: Python<'_>,
    videos: &Bound<'_, PyAny>,
    frames: usize,
    patch: usize,
    samples: usize,
    augment: bool,
    min_variance: f32,
    seed: u64,
) -> PyResult<Py<PyAny>> {
    let spec = learn_spec(
        frames,
        1,
        patch,
        None,
        None,
        None,
        1,
        samples,
        augment,
        min_variance,
        "data",
        seed,
    )?;
    let vs = video_list(videos)?;
    let views: Vec<ArrayView3<'_, f32>> = vs.iter().map(|v| v.as_array()).collect();
    let x = py.detach(|| dict::learn::sample(&views, &spec)).lib()?;
    Ok(x.into_pyarray(py).into_any().unbind())
}

/// The stream of draws of `sample_patches` for attempts `start .. start + count`, over videos of the given
/// shapes: a dict of int64 arrays video, t0, y0, x0, transform (0..16, see PatchTransform::all).
#[pyfunction]
#[pyo3(signature = (shapes, *, frames, patch=7, samples=100_000, augment=false, min_variance=1e-4, seed=0, start=0, count=0))]
#[allow(clippy::too_many_arguments)]
fn patch_draws(
    py: Python<'_>,
    shapes: Vec<(usize, usize, usize)>,
    frames: usize,
    patch: usize,
    samples: usize,
    augment: bool,
    min_variance: f32,
    seed: u64,
    start: usize,
    count: usize,
) -> PyResult<Py<PyAny>> {
    let spec = learn_spec(
        frames,
        1,
        patch,
        None,
        None,
        None,
        1,
        samples,
        augment,
        min_variance,
        "data",
        seed,
    )?;
    let sampling = spec.sampling();
    let all = dict::training::PatchTransform::all();
    let cols = py
        .detach(|| -> codedcam::Result<Array2<i64>> {
            let stream = dict::training::draws(&shapes, &sampling)?;
            let mut cols = Array2::<i64>::zeros((5, count));
            for (i, d) in stream.skip(start).take(count).enumerate() {
                let tr = all.iter().position(|t| *t == d.transform).unwrap_or(0);
                for (r, v) in [d.video, d.t0, d.y0, d.x0, tr].into_iter().enumerate() {
                    cols[[r, i]] = v as i64;
                }
            }
            Ok(cols)
        })
        .lib()?;
    let out = PyDict::new(py);
    for (r, name) in ["video", "t0", "y0", "x0", "transform"].iter().enumerate() {
        out.set_item(name, cols.row(r).to_owned().into_pyarray(py))?;
    }
    Ok(out.into_any().unbind())
}

/// Evaluates draws on one video (the `index`-th of the training set, for messages): returns (accepted, patches)
/// — a bool array over the draws and the accepted patches (n, T*M*M) float32, transformed, in draw order.
#[pyfunction]
#[pyo3(signature = (video, index, t0, y0, x0, transform, *, frames, patch=7, min_variance=1e-4))]
#[allow(clippy::too_many_arguments)]
fn evaluate_draws(
    py: Python<'_>,
    video: &Bound<'_, PyAny>,
    index: usize,
    t0: Vec<usize>,
    y0: Vec<usize>,
    x0: Vec<usize>,
    transform: Vec<usize>,
    frames: usize,
    patch: usize,
    min_variance: f32,
) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let v = array::<f32, ndarray::Ix3>(video, "video", "(T, H, W)")?;
    let view = v.as_array();
    let n = t0.len();
    if [y0.len(), x0.len(), transform.len()] != [n, n, n] {
        return Err(PyValueError::new_err(
            "t0, y0, x0 and transform must have the same length",
        ));
    }
    let sampling = dict::training::PatchSampling {
        patch,
        frames,
        min_variance,
        ..Default::default()
    };
    let all = dict::training::PatchTransform::all();
    let (vt, vh, vw) = view.dim();
    let (accepted, patches) = py
        .detach(|| -> codedcam::Result<(Vec<bool>, Array2<f32>)> {
            codedcam::video::check_finite(&format!("training video {index}"), view)?;
            let dim = frames * patch * patch;
            let mut buf = vec![0f32; dim];
            let mut out = vec![0f32; dim];
            let mut rows: Vec<f32> = Vec::new();
            let mut accepted = Vec::with_capacity(n);
            for i in 0..n {
                if t0[i] + frames > vt
                    || y0[i] + patch > vh
                    || x0[i] + patch > vw
                    || transform[i] >= 16
                {
                    return Err(codedcam::Error::param(
                        "draw",
                        format!("draw {i} does not fit in training video {index}"),
                    ));
                }
                let d = dict::training::Draw {
                    video: index,
                    t0: t0[i],
                    y0: y0[i],
                    x0: x0[i],
                    transform: all[transform[i]],
                };
                let ok = dict::training::accept(view, &d, &sampling, &mut buf, &mut out);
                if ok {
                    rows.extend_from_slice(&out);
                }
                accepted.push(ok);
            }
            let k = rows.len() / dim;
            Ok((
                accepted,
                Array2::from_shape_vec((k, dim), rows).expect("whole rows"),
            ))
        })
        .lib()?;
    Ok((
        ndarray::Array1::from(accepted)
            .into_pyarray(py)
            .into_any()
            .unbind(),
        patches.into_pyarray(py).into_any().unbind(),
    ))
}

/// Raises the sampler's ValueError for finding only `found` of `samples` patches in `attempts` draws.
#[pyfunction]
#[pyo3(signature = (found, attempts, *, samples, min_variance=1e-4))]
fn sampling_shortfall(
    found: usize,
    attempts: usize,
    samples: usize,
    min_variance: f32,
) -> PyResult<()> {
    let p = dict::training::PatchSampling {
        patches: samples,
        min_variance,
        ..Default::default()
    };
    Err(lib_err(dict::training::shortfall(found, attempts, &p)))
}

/// Runs K-SVD on training patches with the spec's parameters, reporting to `callback(iteration, rms_error)`
/// after every iteration (a callback returning False stops training there).
fn run_learning(
    py: Python<'_>,
    data: ndarray::ArrayView2<'_, f32>,
    spec: &LearnSpec,
    callback: Option<&Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    let callback = callback
        .filter(|c| !c.is_none())
        .map(|c| c.clone().unbind());
    let mut failure: Option<PyErr> = None;
    let state = py
        .detach(|| {
            dict::learn::learn_from(data, spec, None, |info, _| {
                let Some(cb) = &callback else {
                    return ControlFlow::Continue(());
                };
                Python::attach(
                    |py| match cb.bind(py).call1((info.iteration, info.rms_error)) {
                        Ok(r) if r.is(pyo3::types::PyBool::new(py, false)) => {
                            ControlFlow::Break(())
                        }
                        Ok(_) => match py.check_signals() {
                            Ok(()) => ControlFlow::Continue(()),
                            Err(e) => {
                                failure = Some(e);
                                ControlFlow::Break(())
                            }
                        },
                        Err(e) => {
                            failure = Some(e);
                            ControlFlow::Break(())
                        }
                    },
                )
            })
        })
        .lib()?;
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(state
        .dictionary
        .to_array4()
        .into_pyarray(py)
        .into_any()
        .unbind())
}

/// Learns a dictionary (K, T, M, M) float32 from videos with K-SVD (`codedcam train`).
#[pyfunction]
#[pyo3(signature = (videos, *, frames, atoms, patch=7, sparsity=None, tolerance=None, max_atoms=None, iterations=10, samples=100_000, augment=false, min_variance=1e-4, init="data", seed=0, callback=None))]
#[allow(clippy::too_many_arguments)]
fn train(
    py: Python<'_>,
    videos: &Bound<'_, PyAny>,
    frames: usize,
    atoms: usize,
    patch: usize,
    sparsity: Option<usize>,
    tolerance: Option<f32>,
    max_atoms: Option<usize>,
    iterations: usize,
    samples: usize,
    augment: bool,
    min_variance: f32,
    init: &str,
    seed: u64,
    callback: Option<&Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    let spec = learn_spec(
        frames,
        atoms,
        patch,
        sparsity,
        tolerance,
        max_atoms,
        iterations,
        samples,
        augment,
        min_variance,
        init,
        seed,
    )?;
    spec.ksvd_params().lib()?;
    let vs = video_list(videos)?;
    let views: Vec<ArrayView3<'_, f32>> = vs.iter().map(|v| v.as_array()).collect();
    let data = py.detach(|| dict::learn::sample(&views, &spec)).lib()?;
    run_learning(py, data.view(), &spec, callback)
}

/// Learns a dictionary from training patches (P, T*M*M) float32 (e.g. from `sample_patches`).
#[pyfunction]
#[pyo3(signature = (patches, *, frames, atoms, patch=7, sparsity=None, tolerance=None, max_atoms=None, iterations=10, seed=0, init="data", callback=None))]
#[allow(clippy::too_many_arguments)]
fn train_patches(
    py: Python<'_>,
    patches: &Bound<'_, PyAny>,
    frames: usize,
    atoms: usize,
    patch: usize,
    sparsity: Option<usize>,
    tolerance: Option<f32>,
    max_atoms: Option<usize>,
    iterations: usize,
    seed: u64,
    init: &str,
    callback: Option<&Bound<'_, PyAny>>,
) -> PyResult<Py<PyAny>> {
    let x = array::<f32, ndarray::Ix2>(patches, "patches", "(P, T*M*M)")?;
    let spec = learn_spec(
        frames,
        atoms,
        patch,
        sparsity,
        tolerance,
        max_atoms,
        iterations,
        x.shape()[0],
        false,
        1e-4,
        init,
        seed,
    )?;
    run_learning(py, x.as_array(), &spec, callback)
}

// ---------------------------------------------------------------------------------------------------------
// Metrics

fn pair<'py>(
    truth: &Bound<'py, PyAny>,
    estimate: &Bound<'py, PyAny>,
) -> PyResult<(
    numpy::PyReadonlyArray3<'py, f32>,
    numpy::PyReadonlyArray3<'py, f32>,
)> {
    Ok((
        array::<f32, ndarray::Ix3>(truth, "truth", "(T, H, W)")?,
        array::<f32, ndarray::Ix3>(estimate, "estimate", "(T, H, W)")?,
    ))
}

/// PSNR, SSIM and RMSE of an estimate against the truth, both (T, H, W) float32 (`codedcam eval --json`): a dict
/// with psnr, ssim, rmse (per-frame means), psnr_volume, rmse_volume and per_frame.
#[pyfunction]
fn evaluate(
    py: Python<'_>,
    truth: &Bound<'_, PyAny>,
    estimate: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let (t, e) = pair(truth, estimate)?;
    let (tv, ev) = (t.as_array(), e.as_array());
    let r = py.detach(|| codedcam::metric::evaluate(tv, ev)).lib()?;
    to_py(py, &r)
}

/// PSNR and RMSE over all three channels and SSIM per channel averaged, of a colour estimate against the
/// truth, both (T, H, W, 3) float32 (`codedcam eval --colour --json`); the dict of `evaluate`.
#[pyfunction]
fn evaluate_colour(
    py: Python<'_>,
    truth: &Bound<'_, PyAny>,
    estimate: &Bound<'_, PyAny>,
) -> PyResult<Py<PyAny>> {
    let t = array::<f32, ndarray::Ix4>(truth, "truth", "(T, H, W, 3)")?;
    let e = array::<f32, ndarray::Ix4>(estimate, "estimate", "(T, H, W, 3)")?;
    let (tv, ev) = (t.as_array(), e.as_array());
    let r = py
        .detach(|| codedcam::metric::evaluate_colour(tv, ev))
        .lib()?;
    to_py(py, &r)
}

/// Mean per-frame PSNR (dB, peak 1).
#[pyfunction]
fn psnr(py: Python<'_>, truth: &Bound<'_, PyAny>, estimate: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (t, e) = pair(truth, estimate)?;
    let (tv, ev) = (t.as_array(), e.as_array());
    Ok(py.detach(|| codedcam::metric::psnr(tv, ev)).lib()?.mean)
}

/// Mean per-frame SSIM (Wang et al. 2004, 11 x 11 Gaussian window).
#[pyfunction]
fn ssim(py: Python<'_>, truth: &Bound<'_, PyAny>, estimate: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (t, e) = pair(truth, estimate)?;
    let (tv, ev) = (t.as_array(), e.as_array());
    Ok(py.detach(|| codedcam::metric::ssim(tv, ev)).lib()?.mean)
}

/// Mean per-frame normalised RMSE (the paper's).
#[pyfunction]
fn rmse(py: Python<'_>, truth: &Bound<'_, PyAny>, estimate: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (t, e) = pair(truth, estimate)?;
    let (tv, ev) = (t.as_array(), e.as_array());
    Ok(py.detach(|| codedcam::metric::rmse(tv, ev)).lib()?.mean)
}

// ---------------------------------------------------------------------------------------------------------
// Files

/// A video (T, H, W) float32 from a file (.npy, PNG frame folder, .mat with var) or a built-in scene
/// `scene:NAME[:TxHxW[:SEED]]`.
#[pyfunction]
#[pyo3(signature = (path, var=None))]
fn load_video(py: Python<'_>, path: PathBuf, var: Option<String>) -> PyResult<Py<PyAny>> {
    let spec = path.to_string_lossy().into_owned();
    let v = py
        .detach(|| codedcam_io::inputs::load_video_spec(&spec, var.as_deref()))
        .io()?;
    Ok(v.into_pyarray(py).into_any().unbind())
}

/// A mask (T, H, W) from a file: uint8 when binary, float32 when measured.
#[pyfunction]
#[pyo3(signature = (path, var=None))]
fn load_mask(py: Python<'_>, path: PathBuf, var: Option<String>) -> PyResult<Py<PyAny>> {
    let m = py
        .detach(|| codedcam_io::inputs::load_any_mask(&path, var.as_deref()))
        .io()?;
    Ok(mask_out(py, m))
}

/// One coded image (H, W) float32 from a file holding an image or a stack (N, H, W) (`index` picks one).
#[pyfunction]
#[pyo3(signature = (path, var=None, index=None))]
fn load_coded(
    py: Python<'_>,
    path: PathBuf,
    var: Option<String>,
    index: Option<usize>,
) -> PyResult<Py<PyAny>> {
    let c = py
        .detach(|| codedcam_io::inputs::load_coded_image(&path, var.as_deref(), index))
        .io()?;
    Ok(c.into_pyarray(py).into_any().unbind())
}

/// Any supported file as an array of its stored dtype and shape (MATLAB (H, W, T) transposed to (T, H, W)).
#[pyfunction]
#[pyo3(signature = (path, var=None))]
fn load_array(py: Python<'_>, path: PathBuf, var: Option<String>) -> PyResult<Py<PyAny>> {
    let a = py
        .detach(|| codedcam_io::load_array(&path, var.as_deref()))
        .io()?;
    Ok(io_array_out(py, a))
}

/// A dictionary file (K, T, M, M) as float32.
#[pyfunction]
fn load_dictionary(py: Python<'_>, path: PathBuf) -> PyResult<Py<PyAny>> {
    let d = py
        .detach(|| codedcam_io::inputs::load_dictionary(&path))
        .io()?;
    Ok(d.to_array4().into_pyarray(py).into_any().unbind())
}

/// Writes a dictionary (K, T, M, M) float32 (checked: unit-norm atoms) as .npy, atomically.
#[pyfunction]
fn save_dictionary(py: Python<'_>, path: PathBuf, dictionary: &Bound<'_, PyAny>) -> PyResult<()> {
    let d = dict_arg(dictionary, "dictionary")?;
    py.detach(|| codedcam_io::inputs::save_dictionary(&path, &d))
        .io()
}

macro_rules! save_as {
    ($py:expr, $path:expr, $a:expr, $($t:ty),*) => {{
        $(
            if is::<$t>($a) {
                let r = $a.cast::<PyArrayDyn<$t>>()?.readonly();
                let view = r.as_array();
                return $py.detach(|| codedcam_io::save_npy(&$path, &view)).io();
            }
        )*
    }};
}

/// Writes any array of a numeric dtype (uint8..uint64, int8..int64, float32, float64) as .npy (C order,
/// little-endian, byte-identical to numpy.save), atomically.
#[pyfunction]
fn save_npy(py: Python<'_>, path: PathBuf, array: &Bound<'_, PyAny>) -> PyResult<()> {
    let dtypes = "a numeric dtype (uint8..uint64, int8..int64, float32, float64)";
    let a = array.cast::<PyUntypedArray>().map_err(|_| {
        PyTypeError::new_err(format!(
            "array: expected a numpy.ndarray of {dtypes}, got {}",
            type_name(array)
        ))
    })?;
    let a = untyped(array, "array", a.ndim(), "", dtypes)?;
    save_as!(py, path, a, u8, u16, u32, u64, i8, i16, i32, i64, f32, f64);
    Err(PyTypeError::new_err(format!(
        "array: expected {dtypes}, got {}",
        dtype_name(a)
    )))
}

fn depth(bits: u32) -> PyResult<codedcam_io::BitDepth> {
    match bits {
        8 => Ok(codedcam_io::BitDepth::Eight),
        16 => Ok(codedcam_io::BitDepth::Sixteen),
        _ => Err(PyValueError::new_err(format!(
            "bits: expected 8 or 16, got {bits}"
        ))),
    }
}

/// Writes a grey PNG of an image (H, W) float32 with values in [0, 1] (clipped), 8 or 16 bits.
#[pyfunction]
#[pyo3(signature = (path, image, *, bits=8))]
fn save_png(py: Python<'_>, path: PathBuf, image: &Bound<'_, PyAny>, bits: u32) -> PyResult<()> {
    let a = array::<f32, ndarray::Ix2>(image, "image", "(H, W)")?;
    let d = depth(bits)?;
    let view = a.as_array();
    py.detach(|| codedcam_io::save_png(&path, view, d)).io()
}

/// Writes a video (T, H, W) float32 in [0, 1] (clipped) as a folder of grey PNG frames.
#[pyfunction]
#[pyo3(signature = (path, video, *, bits=8))]
fn save_png_frames(
    py: Python<'_>,
    path: PathBuf,
    video: &Bound<'_, PyAny>,
    bits: u32,
) -> PyResult<()> {
    let a = array::<f32, ndarray::Ix3>(video, "video", "(T, H, W)")?;
    let d = depth(bits)?;
    let view = a.as_array();
    py.detach(|| codedcam_io::save_png_frames(&path, view, d))
        .io()
}

/// Writes an animated grey GIF of one or more videos (T, H, W) float32 side by side.
#[pyfunction]
#[pyo3(signature = (path, videos, *, delay_cs=8))]
fn save_gif(
    py: Python<'_>,
    path: PathBuf,
    videos: &Bound<'_, PyAny>,
    delay_cs: u16,
) -> PyResult<()> {
    let vs = video_list(videos)?;
    let views: Vec<ArrayView3<'_, f32>> = vs.iter().map(|v| v.as_array()).collect();
    py.detach(|| codedcam_io::save_gif(&path, &views, delay_cs))
        .io()
}

/// Runs one of the paper's studies (`codedcam study`) and returns its rows, one dict per row of
/// `results.csv` (keys in the CSV's column order). Without `output` the study runs in a temporary folder that
/// is removed afterwards.
#[pyfunction]
#[pyo3(signature = (name, videos=Vec::new(), *, quick=false, config=None, var=None, output=None))]
fn study(
    py: Python<'_>,
    name: &str,
    videos: Vec<String>,
    quick: bool,
    config: Option<PathBuf>,
    var: Option<String>,
    output: Option<PathBuf>,
) -> PyResult<Py<PyAny>> {
    use codedcam_io::study::{self, Request, Value};
    let request = Request {
        name,
        quick,
        config: config.as_deref(),
        videos: &videos,
        var: var.as_deref(),
    };
    let temporary = match output {
        Some(_) => None,
        None => Some(tempfile::tempdir().map_err(|e| {
            PyOSError::new_err(format!("cannot create a temporary study folder: {e}"))
        })?),
    };
    let (dir, label) = match (&output, &temporary) {
        (Some(o), _) => (o.clone(), "output"),
        (None, Some(t)) => (t.path().join("study"), "the temporary folder"),
        (None, None) => unreachable!("one of the two is set"),
    };
    let results = py
        .detach(|| study::request(&request, &dir, label, &|_| {}))
        .map_err(|e| {
            if e.is_io() {
                PyOSError::new_err(e.to_string())
            } else {
                PyValueError::new_err(e.to_string())
            }
        })?;
    let rows = PyList::empty(py);
    for r in &results.rows {
        let d = PyDict::new(py);
        for (c, v) in results.columns.iter().zip(r) {
            match v {
                Value::Int(i) => d.set_item(c, i)?,
                Value::Float(f) => d.set_item(c, f)?,
                Value::Text(t) => d.set_item(c, t)?,
            }
        }
        rows.append(d)?;
    }
    Ok(rows.into_any().unbind())
}

/// A colour video (T, H, W, 3) float32 from a file (.npy (T, H, W, 3), a folder of RGB PNG frames) or a
/// built-in scene rendered in colour.
#[pyfunction]
#[pyo3(signature = (path, var=None))]
fn load_colour_video(py: Python<'_>, path: PathBuf, var: Option<String>) -> PyResult<Py<PyAny>> {
    let spec = path.to_string_lossy().into_owned();
    let v = py
        .detach(|| codedcam_io::inputs::load_colour_video_spec(&spec, var.as_deref()))
        .io()?;
    Ok(v.into_pyarray(py).into_any().unbind())
}

/// Writes a colour video (T, H, W, 3) float32 in [0, 1] (clipped) as a folder of RGB PNG frames.
#[pyfunction]
#[pyo3(signature = (path, video, *, bits=8))]
fn save_colour_png_frames(
    py: Python<'_>,
    path: PathBuf,
    video: &Bound<'_, PyAny>,
    bits: u32,
) -> PyResult<()> {
    let a = array::<f32, ndarray::Ix4>(video, "video", "(T, H, W, 3)")?;
    let d = depth(bits)?;
    let view = a.as_array();
    py.detach(|| codedcam_io::colour::write_frames(&path, view, d))
        .io()
}

/// Writes an animated colour GIF of one or more colour videos (T, H, W, 3) float32 side by side.
#[pyfunction]
#[pyo3(signature = (path, videos, *, delay_cs=8))]
fn save_colour_gif(
    py: Python<'_>,
    path: PathBuf,
    videos: Vec<Bound<'_, PyAny>>,
    delay_cs: u16,
) -> PyResult<()> {
    let arrays = videos
        .iter()
        .enumerate()
        .map(|(i, v)| array::<f32, ndarray::Ix4>(v, &format!("videos[{i}]"), "(T, H, W, 3)"))
        .collect::<PyResult<Vec<_>>>()?;
    let views: Vec<ndarray::ArrayView4<'_, f32>> = arrays.iter().map(|v| v.as_array()).collect();
    py.detach(|| codedcam_io::colour::write_gif(&path, &views, delay_cs))
        .io()
}

/// The library's defaults of the front ends' parameters (the Python wrappers take their defaults from here).
#[pyfunction]
fn defaults(py: Python<'_>) -> PyResult<Py<PyAny>> {
    let o = SolverOptions::default();
    let l = LearnSpec::new(0, 0);
    let g = o.gap_tv();
    let d = PyDict::new(py);
    d.set_item("sparsity", o.omp.sparsity)?;
    d.set_item("tolerance", o.omp.tolerance)?;
    d.set_item("stride", o.omp.stride)?;
    d.set_item("iterations", g.iterations)?;
    d.set_item("tv_weight", g.tv_weight)?;
    d.set_item("tv_weight_final", g.tv_weight_final)?;
    d.set_item("clip", o.clip)?;
    d.set_item("patch", l.patch)?;
    d.set_item("train_iterations", l.iterations)?;
    d.set_item("samples", l.samples)?;
    d.set_item("augment", l.augment)?;
    d.set_item("min_variance", l.min_variance)?;
    d.set_item("window", codedcam::shutter::DEFAULT_PATCH)?;
    d.set_item("scene", codedcam_io::inputs::SCENE_DEFAULT)?;
    Ok(d.into_any().unbind())
}

/// The native part of the `codedcam` Python package.
#[pymodule]
fn _codedcam(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(defaults, m)?)?;
    m.add_function(wrap_pyfunction!(shutter_kinds, m)?)?;
    m.add_function(wrap_pyfunction!(generate_mask, m)?)?;
    m.add_function(wrap_pyfunction!(check_mask, m)?)?;
    m.add_function(wrap_pyfunction!(scene_names, m)?)?;
    m.add_function(wrap_pyfunction!(render_scene, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct_tile, m)?)?;
    m.add_function(wrap_pyfunction!(solvers, m)?)?;
    m.add_function(wrap_pyfunction!(features, m)?)?;
    m.add_function(wrap_pyfunction!(check_tiling, m)?)?;
    m.add_function(wrap_pyfunction!(analytic_dictionary, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_dictionary, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_dictionaries, m)?)?;
    m.add_function(wrap_pyfunction!(merge_dictionaries, m)?)?;
    m.add_function(wrap_pyfunction!(sample_patches, m)?)?;
    m.add_function(wrap_pyfunction!(patch_draws, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_draws, m)?)?;
    m.add_function(wrap_pyfunction!(sampling_shortfall, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add_function(wrap_pyfunction!(train_patches, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_colour, m)?)?;
    m.add_function(wrap_pyfunction!(load_colour_video, m)?)?;
    m.add_function(wrap_pyfunction!(save_colour_png_frames, m)?)?;
    m.add_function(wrap_pyfunction!(save_colour_gif, m)?)?;
    m.add_function(wrap_pyfunction!(psnr, m)?)?;
    m.add_function(wrap_pyfunction!(ssim, m)?)?;
    m.add_function(wrap_pyfunction!(rmse, m)?)?;
    m.add_function(wrap_pyfunction!(load_video, m)?)?;
    m.add_function(wrap_pyfunction!(load_mask, m)?)?;
    m.add_function(wrap_pyfunction!(load_coded, m)?)?;
    m.add_function(wrap_pyfunction!(load_array, m)?)?;
    m.add_function(wrap_pyfunction!(load_dictionary, m)?)?;
    m.add_function(wrap_pyfunction!(save_dictionary, m)?)?;
    m.add_function(wrap_pyfunction!(save_npy, m)?)?;
    m.add_function(wrap_pyfunction!(save_png, m)?)?;
    m.add_function(wrap_pyfunction!(save_png_frames, m)?)?;
    m.add_function(wrap_pyfunction!(save_gif, m)?)?;
    m.add_function(wrap_pyfunction!(study, m)?)?;
    m.add("STUDIES", codedcam_io::study::STUDIES.to_vec())?;
    Ok(())
}
