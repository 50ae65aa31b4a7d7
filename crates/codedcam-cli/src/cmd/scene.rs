use anyhow::{Context, Result};
use clap::Args;
use codedcam::scene::SceneKind;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct SceneArgs {
    /// Scene: translate, rotate, zoom, occlusion, deform, mix
    #[arg(value_name = "NAME")]
    name: SceneKind,
    /// Sub-frames T
    #[arg(long, value_name = "T", default_value_t = 36)]
    frames: usize,
    /// Height H in pixels
    #[arg(long, value_name = "H", default_value_t = 256)]
    height: usize,
    /// Width W in pixels
    #[arg(long, value_name = "W", default_value_t = 256)]
    width: usize,
    /// Random seed of the scene's content
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Render in colour, (T, H, W, 3): .npy, .gif or a folder of RGB PNG frames
    #[arg(long)]
    colour: bool,
    /// Output: .npy (T, H, W) f32, .tif (f32 stack), .gif, or a folder of 8-bit PNG frames
    #[arg(short, long, value_name = "OUT")]
    output: PathBuf,
}

pub fn run(a: SceneArgs) -> Result<()> {
    let out = super::Output::video(&a.output, "-o")?;
    // The scene, its rendering buffers and the encoded output.
    super::check_video_memory(
        "rendering the scene (--frames / --height / --width)",
        (a.frames, a.height, a.width),
        if a.colour { 9 } else { 3 },
    )?;
    if a.colour {
        if super::is_tiff(&a.output) {
            anyhow::bail!(
                "-o {}: a colour scene is written as .npy, .gif or PNG frames, not TIFF",
                a.output.display()
            );
        }
        let video = codedcam::scene::render_colour(a.name, a.seed, a.frames, a.height, a.width)
            .context("--frames / --height / --width")?;
        super::save_colour_video(&out.path, video.view())?;
        return out.commit();
    }
    let video = codedcam::scene::render(a.name, a.seed, a.frames, a.height, a.width)
        .context("--frames / --height / --width")?;
    super::save_video(&out.path, video.view())?;
    out.commit()
}
