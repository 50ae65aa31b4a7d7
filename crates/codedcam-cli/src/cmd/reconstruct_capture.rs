//! `reconstruct` on a whole capture: an (N, H, W) stack of coded images (without --index) or a folder of
//! coded images, every image with the same mask, solver and settings.
//!
//! The mask's operator, the dictionary and the thread pool are made once for all images. Each finished video
//! is written at once into a work folder beside the first output (`OUT.partial/`, with `capture.json`
//! naming the input, the mask and the settings, and `NNNNN.npy` per image, each renamed into place when
//! complete). A run that is interrupted keeps that folder; the same command run again finds it, checks that
//! it belongs to the same input and settings, and skips the images already done. The outputs appear only
//! when every image is done (staged and committed together); then the work folder is removed.

use super::reconstruct::{ReconstructArgs, Setup};
use anyhow::{bail, Context, Result};
use codedcam::solve::method::{self, SolverProgress};
use codedcam::video::fmt_shape;
use ndarray::{s, Array3, ArrayView2, Axis};
use std::fs;
use std::path::{Path, PathBuf};

/// The coded images of a capture, in order, with a name for each (its folder under --videos-dir).
pub struct Capture {
    images: Array3<f32>,
    names: Vec<String>,
    /// What CODED was, for messages and the work folder's record.
    source: String,
}

/// File types a folder of coded images may hold (others are left alone).
const IMAGE_EXTENSIONS: [&str; 5] = ["npy", "png", "tif", "tiff", "mat"];

impl Capture {
    /// The capture CODED holds, or `None` when it is one coded image (a 2-D file, a stack of one image, or
    /// an image picked with --index): a folder of coded images, or an (N, H, W) stack with N ≥ 2.
    pub fn detect(a: &ReconstructArgs) -> Result<Option<Capture>> {
        let path = &a.coded;
        if path.is_dir() {
            if a.index.is_some() {
                bail!(
                    "--index picks one image of a stack file, but CODED {} is a folder",
                    path.display()
                );
            }
            return Capture::folder(path, a.var.as_deref()).map(Some);
        }
        if a.index.is_some() || !path.is_file() {
            return Ok(None);
        }
        let raw = codedcam_io::load_array(path, a.var.as_deref())
            .with_context(|| format!("reading the coded images (CODED {})", path.display()))?
            .to_f32(codedcam_io::Scale::Raw);
        if raw.ndim() != 3 || raw.shape()[0] < 2 {
            return Ok(None);
        }
        let images = raw.into_dimensionality::<ndarray::Ix3>().expect("3-D");
        codedcam::video::check_finite("coded images", images.view())
            .with_context(|| format!("CODED {}", path.display()))?;
        let n = images.shape()[0];
        let digits = (n - 1).to_string().len().max(5);
        Ok(Some(Capture {
            names: (0..n).map(|i| format!("{i:0digits$}")).collect(),
            images,
            source: format!("{} (stack)", absolute(path).display()),
        }))
    }

    /// Every coded image of a folder (.npy, .png, .tif, .mat files, in name order), each (H, W).
    fn folder(dir: &Path, var: Option<&str>) -> Result<Capture> {
        let mut files: Vec<PathBuf> = fs::read_dir(dir)
            .with_context(|| format!("listing the coded images (CODED {})", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let hidden = p
                    .file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with('.'));
                let ext = p
                    .extension()
                    .map(|e| e.to_string_lossy().to_ascii_lowercase());
                p.is_file()
                    && !hidden
                    && ext.is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.as_str()))
            })
            .collect();
        files.sort();
        if files.is_empty() {
            bail!(
                "CODED {} is a folder without coded images (expected .npy, .png, .tif or .mat files)",
                dir.display()
            );
        }
        let mut images: Option<Array3<f32>> = None;
        let mut names = Vec::with_capacity(files.len());
        for (i, f) in files.iter().enumerate() {
            let img = codedcam_io::inputs::load_coded_image(f, var, None).with_context(|| {
                format!(
                    "reading the coded images (CODED {}): {}",
                    dir.display(),
                    f.display()
                )
            })?;
            let all = images.get_or_insert_with(|| {
                let (h, w) = img.dim();
                Array3::zeros((files.len(), h, w))
            });
            if img.dim() != (all.shape()[1], all.shape()[2]) {
                bail!(
                    "the coded images of CODED {} differ in size: {} is {} but {} is {}",
                    dir.display(),
                    files[0].display(),
                    fmt_shape(&all.shape()[1..]),
                    f.display(),
                    fmt_shape(img.shape())
                );
            }
            all.index_axis_mut(Axis(0), i).assign(&img);
            names.push(
                f.file_stem()
                    .map_or_else(|| format!("{i:05}"), |s| s.to_string_lossy().into_owned()),
            );
        }
        let mut seen = std::collections::HashSet::new();
        if let Some(dup) = names.iter().find(|n| !seen.insert(n.as_str())) {
            bail!(
                "two coded images of CODED {} have the same name '{dup}' (e.g. {dup}.npy and {dup}.png); \
                 their videos would share a folder",
                dir.display()
            );
        }
        Ok(Capture {
            images: images.expect("at least one image"),
            names,
            source: format!("{} (folder)", absolute(dir).display()),
        })
    }

    /// Number of coded images.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Image size (H, W).
    pub fn image_dim(&self) -> (usize, usize) {
        (self.images.shape()[1], self.images.shape()[2])
    }

    fn image(&self, i: usize) -> ArrayView2<'_, f32> {
        self.images.index_axis(Axis(0), i)
    }
}

fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// The outputs of a capture, checked before any work.
struct Staged {
    outputs: codedcam_io::atomic::Outputs,
    /// `-o`: the staged path and whether it is a TIFF stack.
    video: Option<(PathBuf, bool)>,
    videos_dir: Option<PathBuf>,
    png_dir: Option<PathBuf>,
    gif: Option<PathBuf>,
    /// The work folder of finished images.
    work: PathBuf,
}

/// The marker file of a --videos-dir folder (so that a later run may replace it as a whole).
const VIDEOS_MARKER: &str = ".codedcam-videos";
/// The record of a work folder: which input, mask and settings its images belong to.
const RECORD: &str = "capture.json";

fn stage(a: &ReconstructArgs) -> Result<Staged> {
    let mut outputs = codedcam_io::atomic::Outputs::new();
    let video = match &a.output {
        Some(o) => Some((
            outputs
                .file(o)
                .with_context(|| format!("the output -o {}", o.display()))?,
            super::is_tiff(o),
        )),
        None => None,
    };
    let videos_dir = match &a.videos_dir {
        Some(d) => Some(
            outputs
                .folder_marked(d, VIDEOS_MARKER)
                .with_context(|| format!("the output --videos-dir {}", d.display()))?,
        ),
        None => None,
    };
    let (png_dir, gif) = super::reconstruct::stage_previews(&mut outputs, a)?;
    let first =
        a.output.as_ref().or(a.videos_dir.as_ref()).context(
            "a capture needs -o OUT.npy (all videos in one stack) and/or --videos-dir DIR",
        )?;
    let mut work = first.clone().into_os_string();
    work.push(".partial");
    Ok(Staged {
        outputs,
        video,
        videos_dir,
        png_dir,
        gif,
        work: PathBuf::from(work),
    })
}

/// The record of the work folder: everything the videos depend on. Runs resume only from a folder whose
/// record matches exactly.
fn record(a: &ReconstructArgs, capture: &Capture, setup: &Setup) -> String {
    let crc = |bytes: &[f32]| {
        let mut h = crc32fast::Hasher::new();
        for v in bytes {
            h.update(&v.to_le_bytes());
        }
        h.finalize()
    };
    let images = capture.images.as_standard_layout();
    let mask = setup.mask.operator().map(|op| {
        let m = op.mask().as_standard_layout().into_owned();
        crc(m.as_slice().expect("standard layout"))
    });
    let dict = setup.dict.as_ref().map(|d| {
        let atoms = d.atoms().as_standard_layout().into_owned();
        crc(atoms.as_slice().expect("standard layout"))
    });
    serde_json::to_string_pretty(&serde_json::json!({
        "coded": capture.source,
        "images": capture.len(),
        "shape": images.shape(),
        "coded_crc32": crc(images.as_slice().expect("standard layout")),
        "coded_divide": a.coded_divide,
        "mask": absolute(&a.mask).display().to_string(),
        "mask_crc32": mask.ok(),
        "dict_crc32": dict,
        "solver": setup.solver.to_string(),
        "options": format!("{:?}", setup.options),
    }))
    .expect("a JSON value")
}

/// Opens (or creates) the work folder; returns which images are already done.
fn open_work(work: &Path, record: &str, n: usize) -> Result<Vec<bool>> {
    let rec = work.join(RECORD);
    if work.exists() {
        let old = fs::read_to_string(&rec).with_context(|| {
            format!(
                "{} exists but is not the work folder of a capture (no readable {RECORD}); move it away \
                 or choose another output",
                work.display()
            )
        })?;
        if old != record {
            bail!(
                "{} holds the finished images of another run (a different input, mask or settings, see its \
                 {RECORD}); remove it to start afresh, or run the command that made it to finish that run",
                work.display()
            );
        }
    } else {
        fs::create_dir(work)
            .with_context(|| format!("creating the work folder {}", work.display()))?;
        codedcam_io::atomic::write_file(&rec, |w| {
            w.write_all(record.as_bytes())
                .map_err(|e| codedcam_io::Error::io(&rec, "cannot write", e))
        })
        .context("writing the work folder's record")?;
    }
    Ok((0..n).map(|i| image_file(work, i).is_file()).collect())
}

fn image_file(work: &Path, i: usize) -> PathBuf {
    work.join(format!("{i:05}.npy"))
}

/// A finished image's video from the work folder, checked against the expected shape.
fn load_done(work: &Path, i: usize, dim: (usize, usize, usize)) -> Result<Array3<f32>> {
    let p = image_file(work, i);
    let v = codedcam_io::load_array(&p, None)
        .with_context(|| {
            format!(
                "reading a finished image of the work folder: {}",
                p.display()
            )
        })?
        .to_f32(codedcam_io::Scale::Raw)
        .into_dimensionality::<ndarray::Ix3>()
        .ok()
        .filter(|v| v.dim() == dim);
    v.with_context(|| {
        format!(
            "{} is not a {} video; remove the work folder {} to start afresh",
            p.display(),
            fmt_shape(&[dim.0, dim.1, dim.2]),
            work.display()
        )
    })
}

/// Reconstructs every image of `capture` and writes the outputs.
pub fn run(a: &ReconstructArgs, capture: Capture, setup: Setup) -> Result<()> {
    if a.calibration.is_some() {
        bail!("--calibration normalises one raw capture; give CODED as one raw image, not a stack or folder");
    }
    let (t, h, w) = setup.mask.dim();
    if capture.image_dim() != (h, w) {
        bail!(
            "the coded images (CODED {}) are {} but the mask (--mask) is {}: expected coded images of \
             ({h}, {w})",
            capture.source,
            fmt_shape(&[capture.len(), capture.image_dim().0, capture.image_dim().1]),
            fmt_shape(&[t, h, w])
        );
    }
    if let Some(d) = a.coded_divide
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--coded-divide must be a positive number, got {d}");
    }
    let n = capture.len();
    let staged = stage(a)?;
    let whole = staged.video.is_some() || staged.png_dir.is_some() || staged.gif.is_some();
    // The whole capture's video is held for -o, --png-dir and --gif.
    let held = if whole {
        crate::budget::bytes(&[n, t, h, w], 4) * if staged.png_dir.is_some() { 2 } else { 1 }
    } else {
        0
    };
    super::reconstruct::estimate_memory(
        a,
        (t, h, w),
        setup.dict.as_ref(),
        setup.threads,
        held,
        (&setup.mask, &setup.options, setup.solver),
    )?;
    if !matches!(
        setup.solver,
        method::Solver::ThinOut | method::Solver::FlexibleVoxels
    ) {
        super::reconstruct::warn_never_open(&setup.mask.operator().context("--mask")?);
    }
    let record = record(a, &capture, &setup);
    let done = open_work(&staged.work, &record, n)?;
    let skipped = done.iter().filter(|&&d| d).count();
    if skipped > 0 && !a.quiet {
        eprintln!(
            "resuming: {skipped} of {n} images already done in {}",
            staged.work.display()
        );
    }
    let mut all = whole.then(|| Array3::<f32>::zeros((n * t, h, w)));
    let bar = super::reconstruct::progress_bar(
        a.quiet,
        0,
        super::reconstruct::solver_label(setup.solver),
    );
    let solver = setup.solver;
    let mut newly = 0usize;
    codedcam::parallel::with_threads(setup.threads, || -> Result<()> {
        for (i, &finished) in done.iter().enumerate() {
            let video = if finished {
                load_done(&staged.work, i, (t, h, w))?
            } else {
                if a.stop_after.is_some_and(|k| newly >= k) {
                    bail!("stopped after {newly} images (--stop-after); rerun to resume");
                }
                let coded = match a.coded_divide {
                    Some(d) => capture.image(i).mapv(|v| v / d),
                    None => capture.image(i).to_owned(),
                };
                bar.set_message(format!("image {}/{n}", i + 1));
                let observer = |p: SolverProgress| {
                    let per = p.total.max(1) as u64;
                    bar.set_length(per * n as u64);
                    bar.set_position(per * i as u64 + p.done as u64);
                };
                let (video, info) = method::reconstruct(
                    solver,
                    &setup.mask,
                    coded.view(),
                    setup.dict.as_ref(),
                    &setup.options,
                    None,
                    Some(&observer),
                )
                .with_context(|| {
                    format!(
                        "reconstructing image {i} of {} ({})",
                        capture.source,
                        super::reconstruct::solver_context(solver)
                    )
                })?;
                let _ = info;
                codedcam_io::save_npy(image_file(&staged.work, i), &video)
                    .context("writing a finished image into the work folder")?;
                newly += 1;
                video
            };
            if let Some(all) = all.as_mut() {
                all.slice_mut(s![i * t..(i + 1) * t, .., ..]).assign(&video);
            }
        }
        Ok(())
    })
    .context("--threads")??;
    bar.finish_and_clear();
    if !a.quiet {
        eprintln!(
            "{n} coded images reconstructed ({} now, {skipped} resumed)",
            n - skipped
        );
    }
    write_outputs(staged, all.as_ref(), &capture, (t, h, w))
}

fn write_outputs(
    staged: Staged,
    all: Option<&Array3<f32>>,
    capture: &Capture,
    dim: (usize, usize, usize),
) -> Result<()> {
    if let (Some((path, tiff)), Some(all)) = (&staged.video, all) {
        if *tiff {
            codedcam_io::save_tiff(path, all)
        } else {
            codedcam_io::save_npy(path, all)
        }
        .context("writing the output (-o)")?;
    }
    if let (Some(dir), Some(all)) = (&staged.png_dir, all) {
        let shown = all.mapv(|v| v.clamp(0.0, 1.0));
        codedcam_io::save_png_frames(dir, shown.view(), codedcam_io::BitDepth::Eight)
            .context("writing the frames (--png-dir)")?;
    }
    if let (Some(g), Some(all)) = (&staged.gif, all) {
        codedcam_io::save_gif(g, &[all.view()], 8).context("writing the GIF (--gif)")?;
    }
    if let Some(dir) = &staged.videos_dir {
        let io = |e: std::io::Error| anyhow::Error::new(e).context("writing --videos-dir");
        fs::create_dir(dir).map_err(io)?;
        fs::write(dir.join(VIDEOS_MARKER), b"").map_err(io)?;
        for (i, name) in capture.names.iter().enumerate() {
            let sub = dir.join(name);
            fs::create_dir(&sub).map_err(io)?;
            // The finished image as it is in the work folder (checked on the way).
            load_done(&staged.work, i, dim)?;
            fs::copy(image_file(&staged.work, i), sub.join("video.npy")).map_err(io)?;
        }
    }
    staged
        .outputs
        .commit()
        .context("putting the outputs in place (-o, --videos-dir, --png-dir, --gif)")?;
    remove_work(&staged.work, capture.len())
}

/// Removes the work folder once the outputs are in place: only the files a capture writes there.
fn remove_work(work: &Path, n: usize) -> Result<()> {
    for i in 0..n {
        let _ = fs::remove_file(image_file(work, i));
    }
    let _ = fs::remove_file(work.join(RECORD));
    fs::remove_dir(work).with_context(|| {
        format!(
            "the outputs are in place, but the work folder {} could not be removed (it holds other files)",
            work.display()
        )
    })
}
