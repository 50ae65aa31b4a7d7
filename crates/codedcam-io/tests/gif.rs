//! GIF output, decoded back with the `gif` crate.

use codedcam_io::gif::GAP;
use ndarray::Array3;

fn decode(p: &std::path::Path) -> (u16, u16, Vec<(u16, Vec<u8>)>) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(std::fs::File::open(p).unwrap()).unwrap();
    let (w, h) = (d.width(), d.height());
    let palette = d.global_palette().unwrap().to_vec();
    let mut frames = Vec::new();
    while let Some(f) = d.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height), (w, h));
        // Map indices through the palette to grey levels.
        let grey = f.buffer.iter().map(|&i| palette[3 * i as usize]).collect();
        frames.push((f.delay, grey));
    }
    (w, h, frames)
}

#[test]
fn one_video_frame_count_size_and_values() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.gif");
    let v = Array3::from_shape_fn((5, 6, 7), |(t, y, x)| {
        ((t * 42 + y * 7 + x) % 256) as f32 / 255.0
    });
    codedcam_io::save_gif(&p, &[v.view()], 8).unwrap();
    let (w, h, frames) = decode(&p);
    assert_eq!((w, h, frames.len()), (7, 6, 5));
    for (t, (delay, grey)) in frames.iter().enumerate() {
        assert_eq!(*delay, 8);
        for y in 0..6 {
            for x in 0..7 {
                assert_eq!(grey[y * 7 + x] as usize, (t * 42 + y * 7 + x) % 256);
            }
        }
    }
}

#[test]
fn side_by_side_with_gap_and_clipping() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sbs.gif");
    let a = Array3::<f32>::from_elem((3, 4, 5), -2.0); // clipped to 0
    let b = Array3::<f32>::from_elem((3, 4, 6), 9.0); // clipped to 1
    codedcam_io::save_gif(&p, &[a.view(), b.view()], 10).unwrap();
    let (w, h, frames) = decode(&p);
    assert_eq!((w as usize, h, frames.len()), (5 + GAP + 6, 4, 3));
    let row: Vec<u8> = frames[0].1[..w as usize].to_vec();
    let mut want = vec![0u8; 5];
    want.extend(vec![255u8; GAP]);
    want.extend(vec![255u8; 6]);
    assert_eq!(row, want);
}

/// GIF input composites frames as a browser shows them: a partial frame paints its rectangle over the picture
/// (transparent pixels keep what is below), "restore to background" clears its rectangle to black afterwards,
/// "restore to previous" puts back the picture from before the frame. Colours are kept exactly (each frame's
/// own palette, 3 colours here, so no quantisation).
#[test]
fn gif_input_composites_partial_frames_with_their_disposal() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.gif");
    let (w, h) = (8usize, 6usize);
    let base = |x: usize, y: usize| [10 * x as u8 + 5, 20 * y as u8 + 3, 77];
    {
        let f = std::fs::File::create(&p).unwrap();
        let mut enc = gif::Encoder::new(f, w as u16, h as u16, &[]).unwrap();
        // Frame 0: the whole screen, kept.
        let mut rgba: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let [r, g, b] = base(i % w, i / w);
                [r, g, b, 255]
            })
            .collect();
        let mut f0 = gif::Frame::from_rgba(w as u16, h as u16, &mut rgba);
        f0.dispose = gif::DisposalMethod::Keep;
        enc.write_frame(&f0).unwrap();
        // Frame 1: a 4 x 3 red rectangle at (2, 1) with a transparent column, then cleared to background.
        let mut part: Vec<u8> = (0..4 * 3)
            .flat_map(|i| {
                if i % 4 == 1 {
                    [0, 0, 0, 0]
                } else {
                    [255, 0, 0, 255]
                }
            })
            .collect();
        let mut f1 = gif::Frame::from_rgba(4, 3, &mut part);
        (f1.left, f1.top, f1.dispose) = (2, 1, gif::DisposalMethod::Background);
        enc.write_frame(&f1).unwrap();
        // Frame 2: a 3 x 2 green block at (5, 4), then restored to the picture before it.
        let mut part: Vec<u8> = (0..3 * 2).flat_map(|_| [0, 255, 0, 255]).collect();
        let mut f2 = gif::Frame::from_rgba(3, 2, &mut part);
        (f2.left, f2.top, f2.dispose) = (5, 4, gif::DisposalMethod::Previous);
        enc.write_frame(&f2).unwrap();
        // Frame 3: one blue pixel at (0, 0), to show what frame 2's disposal left.
        let mut part = vec![0, 0, 255, 255];
        let mut f3 = gif::Frame::from_rgba(1, 1, &mut part);
        f3.dispose = gif::DisposalMethod::Keep;
        enc.write_frame(&f3).unwrap();
    }
    let a = codedcam_io::gif::read_gif(&p).unwrap();
    assert_eq!(a.shape(), &[4, h, w, 3]);
    let codedcam_io::Array::U8(a) = a else {
        panic!("u8 expected")
    };
    let px = |t: usize, x: usize, y: usize| [a[[t, y, x, 0]], a[[t, y, x, 1]], a[[t, y, x, 2]]];
    let in_red = |x: usize, y: usize| (2..6).contains(&x) && (1..4).contains(&y);
    for y in 0..h {
        for x in 0..w {
            assert_eq!(px(0, x, y), base(x, y), "frame 0 at ({x}, {y})");
            let red = if in_red(x, y) && x != 3 {
                [255, 0, 0]
            } else {
                base(x, y)
            };
            assert_eq!(px(1, x, y), red, "frame 1 at ({x}, {y})");
            // Frame 1's rectangle was cleared to black; frame 2 paints green over it.
            let cleared = if in_red(x, y) { [0, 0, 0] } else { base(x, y) };
            let green = (5..8).contains(&x) && (4..6).contains(&y);
            assert_eq!(
                px(2, x, y),
                if green { [0, 255, 0] } else { cleared },
                "frame 2 at ({x}, {y})"
            );
            let blue = (x, y) == (0, 0);
            assert_eq!(
                px(3, x, y),
                if blue { [0, 0, 255] } else { cleared },
                "frame 3 at ({x}, {y})"
            );
        }
    }
}

/// A GIF that codedcam wrote reads back as the video it showed (grey, 256 levels), side by side.
#[test]
fn gifs_codedcam_writes_read_back_as_videos() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("two.gif");
    let v = Array3::from_shape_fn((3, 5, 4), |(t, y, x)| {
        ((t * 20 + y * 4 + x) % 17) as f32 / 16.0
    });
    codedcam_io::save_gif(&p, &[v.view(), v.view()], 10).unwrap();
    let back = codedcam_io::load_video(&p, None).unwrap();
    assert_eq!(back.dim(), (3, 5, 4 + GAP + 4));
    let q = v.mapv(|x| (x * 255.0).round() / 255.0);
    assert_eq!(back.slice(ndarray::s![.., .., ..4]), q);
    assert_eq!(back.slice(ndarray::s![.., .., 4 + GAP..]), q);
}

/// A few hundred bytes that declare a 65535 x 65535 frame (16 GiB of RGBA) are refused before the frame
/// is allocated: LZW data cannot decode to more than 4096 pixels per code (found by fuzzing, where such a
/// 404-byte file took the decoder to 4 GB).
#[test]
fn a_tiny_gif_declaring_a_huge_frame_is_refused_before_allocating_it() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bomb.gif");
    let mut g = b"GIF89a".to_vec();
    g.extend_from_slice(&[8, 0, 6, 0, 0x80, 0, 0]); // 8 x 6 screen, a global table of 2 colours
    g.extend_from_slice(&[0, 0, 0, 255, 255, 255]);
    g.extend_from_slice(&[0x2c, 0, 0, 0, 0, 0xff, 0xff, 0xff, 0xff, 0]); // a 65535 x 65535 frame at (0, 0)
    g.push(2); // LZW minimum code size
    g.push(200);
    g.extend((0..200).map(|i| (i * 37 % 251) as u8));
    g.extend_from_slice(&[0, 0x3b]);
    std::fs::write(&p, &g).unwrap();
    let e = codedcam_io::gif::read_gif(&p).unwrap_err().to_string();
    assert!(
        e.contains("frame 0 declares 65535x65535 pixels") && e.contains("bomb.gif"),
        "{e}"
    );
    // The same screen with an honest 8 x 6 frame of the same data is not refused for its size.
    g[24..28].copy_from_slice(&[8, 0, 6, 0]);
    std::fs::write(&p, &g).unwrap();
    if let Err(e) = codedcam_io::gif::read_gif(&p) {
        assert!(!e.to_string().contains("declares"), "{e}");
    }
}
