//! TIFF stacks: files written by `tifffile` (tests/fixtures/tiff, made by make_tiff_fixtures.py) read to
//! exactly the arrays numpy saved beside them; what we write reads back equal; broken files are clear errors.

mod common;
use codedcam_io::tiff_stack::{read_tiff, write_tiff};
use codedcam_io::{npy, Array, DType, ErrorKind, Scale};
use common::{assert_err, fixture};
use ndarray::Array3;

fn tif(name: &str) -> std::path::PathBuf {
    fixture(&format!("tiff/{name}"))
}

#[test]
fn tifffile_stacks_read_bit_exact() {
    let cases = [
        ("u8_stack", DType::U8, 3),
        ("u16_stack", DType::U16, 3),
        ("f32_stack", DType::F32, 3),
        ("f32_image", DType::F32, 2),
        ("u16_deflate_predictor", DType::U16, 3),
        ("u8_lzw", DType::U8, 3),
        ("u8_packbits", DType::U8, 3),
        ("f32_tiled", DType::F32, 3),
        ("u16_bigendian", DType::U16, 3),
        ("i16_stack", DType::I16, 3),
        ("mask_0_255", DType::U8, 3),
    ];
    for (name, dtype, ndim) in cases {
        let a = read_tiff(tif(&format!("{name}.tif"))).unwrap();
        let want = npy::read(tif(&format!("{name}.npy"))).unwrap();
        assert_eq!((a.dtype(), a.ndim()), (dtype, ndim), "{name}");
        assert_eq!(a, want, "{name}");
    }
}

#[test]
fn loaders_read_tiff_as_video_mask_and_coded_image() {
    let p = tif("u16_stack.tif");
    let v = codedcam_io::load_video(&p, None).unwrap();
    let Array::U16(raw) = npy::read(tif("u16_stack.npy")).unwrap() else {
        panic!("u16")
    };
    assert_eq!(
        v.into_dyn(),
        raw.mapv(|x| x as f32 / 65535.0),
        "integer video divided by its type's maximum"
    );
    let f = codedcam_io::load_video(tif("f32_stack.tif"), None).unwrap();
    assert_eq!(
        Array::F32(f.into_dyn()),
        npy::read(tif("f32_stack.npy")).unwrap()
    );

    // A black-and-white (0/255) stack is a binary mask; so is a 0/1 one we write.
    let m = codedcam_io::load_mask(tif("mask_0_255.tif"), None).unwrap();
    let Array::U8(want) = npy::read(tif("mask_0_255.npy")).unwrap() else {
        panic!("u8")
    };
    assert_eq!(m.clone().into_dyn(), want.mapv(|x| x / 255));
    let any = codedcam_io::inputs::load_any_mask(tif("mask_0_255.tif"), None).unwrap();
    assert!(matches!(any, codedcam::sensing::Mask::Binary(b) if b == m));
    // u8 values other than 0, 1 and 255 are not a binary mask.
    let e = codedcam_io::load_mask(tif("u8_stack.tif"), None).unwrap_err();
    assert_err(&e, ErrorKind::Parameter, &tif("u8_stack.tif"));

    // A single page is a coded image; one page of a stack is picked by its index.
    let c = codedcam_io::load_coded(tif("f32_image.tif"), None, Scale::Raw).unwrap();
    let Array::F32(want) = npy::read(tif("f32_image.npy")).unwrap() else {
        panic!("f32")
    };
    assert_eq!(c.into_dyn(), want);
    let c = codedcam_io::inputs::load_coded_image(tif("f32_stack.tif"), None, Some(2)).unwrap();
    assert_eq!(c, f_page(2));
    let e = codedcam_io::load_video(tif("f32_image.tif"), None).unwrap_err();
    assert!(e.to_string().contains("2-D"), "{e}");
    let e = codedcam_io::load_array(tif("u8_stack.tif"), Some("x")).unwrap_err();
    assert_eq!(
        e.kind(),
        ErrorKind::Parameter,
        "--var is for .mat files: {e}"
    );
}

fn f_page(i: usize) -> ndarray::Array2<f32> {
    let Array::F32(a) = npy::read(tif("f32_stack.npy")).unwrap() else {
        panic!("f32")
    };
    a.index_axis(ndarray::Axis(0), i)
        .to_owned()
        .into_dimensionality()
        .unwrap()
}

#[test]
fn what_we_write_reads_back_equal() {
    let dir = tempfile::tempdir().unwrap();
    let v =
        Array3::<f32>::from_shape_fn((4, 7, 5), |(t, y, x)| (t * 35 + y * 5 + x) as f32 / 139.0);
    let p = dir.path().join("v.tif");
    write_tiff(&p, &v).unwrap();
    assert_eq!(read_tiff(&p).unwrap(), Array::F32(v.clone().into_dyn()));
    let m = v.mapv(|x| (x > 0.5) as u8);
    let p = dir.path().join("m.tiff");
    codedcam_io::save_tiff(&p, &m).unwrap();
    assert_eq!(codedcam_io::load_mask(&p, None).unwrap(), m);
    let w = v.mapv(|x| (x * 65535.0) as u16);
    write_tiff(&p, &w).unwrap(); // replaces the previous file
    assert_eq!(read_tiff(&p).unwrap(), Array::U16(w.into_dyn()));
    // A view that is not in standard layout is written in its logical order.
    let t = v.view().reversed_axes(); // (5, 7, 4)
    write_tiff(&p, &t).unwrap();
    assert_eq!(read_tiff(&p).unwrap(), Array::F32(t.to_owned().into_dyn()));
    // An (H, W) image is one page.
    let img = v.index_axis(ndarray::Axis(0), 1);
    write_tiff(&p, &img).unwrap();
    assert_eq!(
        read_tiff(&p).unwrap(),
        Array::F32(img.to_owned().into_dyn())
    );
}

#[test]
fn what_cannot_be_written_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.tif");
    let mut v = Array3::<f32>::zeros((2, 3, 3));
    v[[1, 2, 0]] = f32::NAN;
    let e = write_tiff(&p, &v).unwrap_err();
    assert_err(&e, ErrorKind::Encoding, &p);
    let e = write_tiff(&p, &Array3::<u8>::zeros((0, 3, 3))).unwrap_err();
    assert_err(&e, ErrorKind::Encoding, &p);
    let e = write_tiff(&p, &ndarray::Array4::<u8>::zeros((1, 2, 3, 3))).unwrap_err();
    assert_err(&e, ErrorKind::Encoding, &p);
    assert_eq!(common::listing(dir.path()), Vec::<String>::new());
    // An existing file is left as it was when a write fails.
    std::fs::write(&p, b"precious").unwrap();
    assert!(write_tiff(&p, &v).is_err());
    assert_eq!(std::fs::read(&p).unwrap(), b"precious");
}

#[test]
fn broken_files_are_clear_errors() {
    for (name, kind, needle) in [
        ("bad_rgb.tif", ErrorKind::Unsupported, "greyscale"),
        ("bad_two_sizes.tif", ErrorKind::Decoding, "page 1 is 5x4"),
        ("bad_bilevel.tif", ErrorKind::Unsupported, "1-bit"),
        ("bad_huge.tif", ErrorKind::Limits, "limit"),
    ] {
        let p = tif(name);
        let e = read_tiff(&p).unwrap_err();
        assert_err(&e, kind, &p);
        assert!(e.to_string().contains(needle), "{name}: {e}");
    }
    let dir = tempfile::tempdir().unwrap();
    for src in [
        "u16_stack.tif",
        "u16_deflate_predictor.tif",
        "f32_tiled.tif",
    ] {
        let bytes = std::fs::read(tif(src)).unwrap();
        for cut in [3, 12, bytes.len() / 2, bytes.len() - 20] {
            let p = dir.path().join(format!("cut{cut}_{src}"));
            std::fs::write(&p, &bytes[..cut]).unwrap();
            let e = read_tiff(&p)
                .err()
                .unwrap_or_else(|| panic!("{src} cut at {cut} read"));
            assert!(e.to_string().starts_with(&p.display().to_string()), "{e}");
            assert!(
                matches!(e.kind(), ErrorKind::Decoding | ErrorKind::Io),
                "{src} at {cut}: {e}"
            );
        }
    }
}
