//! Writes the seed corpora of the fuzz targets (`fuzz/`): the test files of the readers (from
//! `crates/codedcam-io/tests/fixtures`), files that codedcam itself writes (videos, dictionaries, PNG frames,
//! GIFs), a colour GIF with partial frames, transparency and every disposal method, and the seeds of
//! `codedcam_cli::fuzz::seeds`. Run from the repository root:
//!
//! ```text
//! cargo run -p codedcam-cli --example fuzz_seeds -- fuzz/seeds
//! ```
//!
//! Every seed is checked: each must be accepted by its target's reader, except the torn checkpoint pair,
//! which must be refused, and the test files, some of them hostile, which need only return.

use anyhow::{bail, Context, Result};
use codedcam_cli::fuzz;
use std::path::{Path, PathBuf};

fn main() -> Result<()> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .context("usage: fuzz_seeds OUT_DIR")?,
    );
    fuzz::init();
    let fixtures = Path::new("crates/codedcam-io/tests/fixtures");
    if !fixtures.is_dir() {
        bail!("run from the repository root (no {})", fixtures.display());
    }
    let mut seeds: Vec<(String, String, Vec<u8>)> = fuzz::seeds()?;
    let mut copy = |target: &str, dir: &Path, ext: &str| -> Result<()> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
            .map(|e| e.map(|e| e.path()))
            .collect::<std::io::Result<_>>()?;
        files.sort();
        for p in files {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let big = std::fs::metadata(&p)?.len() > 64 << 10;
            if name.ends_with(ext) && !name.starts_with("v73") && !big {
                seeds.push((target.into(), format!("fixture-{name}"), std::fs::read(&p)?));
            }
        }
        Ok(())
    };
    copy("npy", fixtures, ".npy")?;
    copy("npy", &fixtures.join("tiff"), ".npy")?;
    copy("mat", &fixtures.join("mat"), ".mat")?;
    copy("tiff", &fixtures.join("tiff"), ".tif")?;
    seeds.push(("npy".into(), "video-u8".into(), fuzz::seed_npy()));

    // Files codedcam writes: a scene as a video, PNG frames (8- and 16-bit) and a GIF.
    let tmp = std::env::temp_dir().join(format!("codedcam-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    let video = codedcam_io::inputs::load_video_spec("scene:mix:4x12x16:3", None)?;
    let npy = tmp.join("v.npy");
    codedcam_io::save_npy(&npy, &video)?;
    seeds.push(("npy".into(), "scene-f32".into(), std::fs::read(&npy)?));
    let d = codedcam::dict::dct::overcomplete_dct3(4, 4, 16)?;
    let dict = tmp.join("d.npy");
    codedcam_io::inputs::save_dictionary(&dict, &d)?;
    seeds.push(("npy".into(), "dictionary".into(), std::fs::read(&dict)?));
    for (depth, tag) in [
        (codedcam_io::BitDepth::Eight, "png8"),
        (codedcam_io::BitDepth::Sixteen, "png16"),
    ] {
        let dir = tmp.join(tag);
        codedcam_io::png_frames::write_frames(&dir, video.view(), depth)?;
        let frames: Vec<Vec<u8>> = codedcam_io::png_frames::list_frames(&dir)?
            .iter()
            .map(std::fs::read)
            .collect::<std::io::Result<_>>()?;
        let parts: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        seeds.push(("png_folder".into(), tag.into(), fuzz::pack(&parts)));
    }
    let gif = tmp.join("v.gif");
    codedcam_io::save_gif(&gif, &[video.view(), video.view()], 10)?;
    seeds.push((
        "gif".into(),
        "grey-side-by-side".into(),
        std::fs::read(&gif)?,
    ));
    seeds.push(("gif".into(), "colour-disposal".into(), colour_gif()?));
    std::fs::remove_dir_all(&tmp)?;

    let mut written = 0;
    for (target, name, bytes) in &seeds {
        let ok = match target.as_str() {
            "npy" => fuzz::npy(bytes).map(|_| ()),
            "mat" => fuzz::mat(bytes).map(|_| ()),
            "png_folder" => fuzz::png_folder(bytes).map(|_| ()),
            "gif" => fuzz::gif(bytes).map(|_| ()),
            "tiff" => fuzz::tiff(bytes).map(|_| ()),
            "study_config" => fuzz::study_config(bytes),
            "checkpoint" => fuzz::checkpoint(bytes).map(|_| ()),
            "pattern_manifest" => fuzz::pattern_manifest(bytes).map(|_| ()),
            "calibration" => fuzz::calibration(bytes).map(|_| ()),
            other => bail!("no target {other}"),
        };
        // The test files include hostile ones: they need only return. Every other seed is made to be read,
        // except the torn checkpoint pair, which must be refused.
        match (&ok, name.as_str()) {
            (_, n) if n.starts_with("fixture-") => {}
            (Ok(()), "torn") => bail!("seed {target}/{name} should be refused but was read"),
            (Err(e), n) if n != "torn" => bail!("seed {target}/{name} was refused: {e:#}"),
            _ => {}
        }
        let dir = out.join(target);
        std::fs::create_dir_all(&dir)?;
        std::fs::write(dir.join(name), bytes)?;
        written += 1;
    }
    println!("{written} seeds written to {}", out.display());
    Ok(())
}

/// A 3-frame 8 x 6 colour GIF: a full first frame, then a partial frame with transparency disposed to the
/// background, then one restored to the previous picture.
fn colour_gif() -> Result<Vec<u8>> {
    let mut bytes = vec![];
    {
        let mut enc = gif::Encoder::new(&mut bytes, 8, 6, &[])?;
        enc.set_repeat(gif::Repeat::Infinite)?;
        let mut full: Vec<u8> = (0..8 * 6)
            .flat_map(|i| [(i * 5) as u8, 200 - i as u8, 40, 255])
            .collect();
        let mut f = gif::Frame::from_rgba_speed(8, 6, &mut full, 10);
        f.dispose = gif::DisposalMethod::Keep;
        enc.write_frame(&f)?;
        let mut part: Vec<u8> = (0..4 * 3)
            .flat_map(|i| {
                if i % 3 == 0 {
                    [0, 0, 0, 0]
                } else {
                    [255, 0, i as u8, 255]
                }
            })
            .collect();
        let mut f = gif::Frame::from_rgba_speed(4, 3, &mut part, 10);
        (f.left, f.top, f.dispose) = (2, 1, gif::DisposalMethod::Background);
        enc.write_frame(&f)?;
        let mut part: Vec<u8> = (0..3 * 3).flat_map(|_| [0, 255, 0, 255]).collect();
        let mut f = gif::Frame::from_rgba_speed(3, 3, &mut part, 10);
        (f.left, f.top, f.dispose) = (5, 3, gif::DisposalMethod::Previous);
        enc.write_frame(&f)?;
    }
    Ok(bytes)
}
