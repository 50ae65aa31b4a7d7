//! The shipped dictionaries against the over-complete DCT of their size, as a representation of video they were
//! not trained on (`dict eval`'s measure: random non-flat patches coded by Batch-OMP with 8 atoms).

mod common;
use codedcam::dict::{dct::overcomplete_dct3, ksvd::representation_error, training, Dictionary};
use codedcam::scene::{render, SceneKind};
use codedcam::sparse::OmpParams;
use codedcam::video::Video;
use common::bench_data;

/// Representation PSNR (dB) of `dict` on 20 000 patches of `video` (seed 0, as `dict eval` samples them).
fn representation(dict: &Dictionary, video: &Video) -> f64 {
    let sampling = training::PatchSampling {
        patches: 20_000,
        patch: dict.patch(),
        frames: dict.frames(),
        augment: false,
        seed: 0,
        ..Default::default()
    };
    let patches = training::sample_patches(&[video.view()], &sampling).unwrap();
    representation_error(dict, patches.view(), &OmpParams::sparsity(8))
        .unwrap()
        .psnr
}

/// Asserts that the shipped dictionary for `frames` represents `video` better than the DCT by `margin` dB.
fn beats_dct(frames: usize, name: &str, video: &Video, margin: f64) {
    let shipped = codedcam_io::builtin::dictionary(frames).unwrap();
    let dct = overcomplete_dct3(frames, shipped.patch(), shipped.len()).unwrap();
    let (learned, analytic) = (representation(&shipped, video), representation(&dct, video));
    assert!(
        learned > analytic + margin,
        "T = {frames}, {name}: shipped {learned:.2} dB, DCT {analytic:.2} dB"
    );
}

#[test]
fn shipped_dictionaries_beat_the_dct_on_a_held_out_synthetic_scene() {
    // Seed 201: the dictionaries were trained on seeds 1 to 3 (and Big Buck Bunny).
    let video = render(SceneKind::Mix, 201, 32, 128, 128).unwrap();
    for frames in [9, 18] {
        beats_dct(frames, "mix, seed 201", &video, 1.0);
    }
}

#[test]
#[ignore = "needs ../shared/data"]
fn shipped_dictionaries_beat_the_dct_on_drop_and_runner() {
    let Some(d) = bench_data() else { return };
    for scene in ["drop", "runner"] {
        let video = codedcam_io::load_video(d.join(format!("{scene}/orig.npy")), None).unwrap();
        for frames in [8, 9, 10, 18] {
            beats_dct(frames, scene, &video, 1.0);
        }
    }
}
