//! `.npy`: files written by numpy, round trips, byte-exact output, and every bad input.

mod common;
use codedcam_io::{npy, Array, ErrorKind};
use common::{assert_err, fixture};
use ndarray::{arr1, arr2, Array3, ArrayD, IxDyn};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn f32_2x3() -> ArrayD<f32> {
    arr2(&[[0.0f32, 0.5, 1.0], [0.25, 0.125, (1.0f64 / 3.0) as f32]]).into_dyn()
}

#[test]
fn reads_files_written_by_numpy() {
    assert_eq!(
        npy::read(fixture("u8_2x3.npy")).unwrap(),
        Array::U8(ArrayD::from_shape_vec(IxDyn(&[2, 3]), (0u8..6).collect()).unwrap())
    );
    assert_eq!(
        npy::read(fixture("u16_2x2x3.npy")).unwrap(),
        Array::U16(
            ArrayD::from_shape_vec(IxDyn(&[2, 2, 3]), (0u16..12).map(|v| v * 5000).collect())
                .unwrap()
        )
    );
    assert_eq!(
        npy::read(fixture("f32_2x3.npy")).unwrap(),
        Array::F32(f32_2x3())
    );
    assert_eq!(
        npy::read(fixture("f64_4.npy")).unwrap(),
        Array::F64(arr1(&[0.0, -1.5, 1e-300, 2f64.powi(40)]).into_dyn())
    );
    assert_eq!(
        npy::read(fixture("i16_2x2.npy")).unwrap(),
        Array::I16(arr2(&[[-32768i16, -1], [0, 32767]]).into_dyn())
    );
    // Big-endian files decode to the same values.
    assert_eq!(
        npy::read(fixture("f32_be_2x3.npy")).unwrap(),
        Array::F32(f32_2x3())
    );
    assert_eq!(
        npy::read(fixture("u16_be_2x2.npy")).unwrap(),
        Array::U16(arr2(&[[1u16, 256], [4660, 65535]]).into_dyn())
    );
    // bool reads as u8 0/1: (arange(8) % 3 == 0).
    let b = npy::read(fixture("bool_2x2x2.npy")).unwrap();
    let want: Vec<u8> = (0..8).map(|i| (i % 3 == 0) as u8).collect();
    assert_eq!(
        b,
        Array::U8(ArrayD::from_shape_vec(IxDyn(&[2, 2, 2]), want).unwrap())
    );
}

#[test]
fn writer_output_is_byte_identical_to_numpy() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, Array)> = vec![
        (
            "u8_2x3.npy",
            Array::U8(ArrayD::from_shape_vec(IxDyn(&[2, 3]), (0u8..6).collect()).unwrap()),
        ),
        (
            "u16_2x2x3.npy",
            Array::U16(
                ArrayD::from_shape_vec(IxDyn(&[2, 2, 3]), (0u16..12).map(|v| v * 5000).collect())
                    .unwrap(),
            ),
        ),
        ("f32_2x3.npy", Array::F32(f32_2x3())),
        (
            "f64_4.npy",
            Array::F64(arr1(&[0.0, -1.5, 1e-300, 2f64.powi(40)]).into_dyn()),
        ),
        (
            "i16_2x2.npy",
            Array::I16(arr2(&[[-32768i16, -1], [0, 32767]]).into_dyn()),
        ),
    ];
    for (name, a) in cases {
        let out = dir.path().join(name);
        npy::write_array(&out, &a).unwrap();
        let ours = std::fs::read(&out).unwrap();
        let theirs = std::fs::read(fixture(name)).unwrap();
        assert_eq!(ours, theirs, "{name}: our bytes differ from numpy's");
    }
}

#[test]
fn round_trips_every_dtype_and_layout() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let shape = (3, 5, 4);
    let u8v = Array3::from_shape_fn(shape, |_| rng.random::<u8>());
    let u16v = Array3::from_shape_fn(shape, |_| rng.random::<u16>());
    let f32v = Array3::from_shape_fn(shape, |_| rng.random::<f32>());
    let f64v = Array3::from_shape_fn(shape, |_| rng.random::<f64>() - 0.5);
    let i32v = Array3::from_shape_fn(shape, |_| rng.random::<i32>());
    let u64v = Array3::from_shape_fn(shape, |_| rng.random::<u64>());
    let p = dir.path().join("a.npy");
    npy::write(&p, &u8v).unwrap();
    assert_eq!(npy::read(&p).unwrap(), Array::U8(u8v.into_dyn()));
    npy::write(&p, &u16v).unwrap();
    assert_eq!(npy::read(&p).unwrap(), Array::U16(u16v.into_dyn()));
    npy::write(&p, &f32v).unwrap();
    assert_eq!(npy::read(&p).unwrap(), Array::F32(f32v.clone().into_dyn()));
    npy::write(&p, &f64v).unwrap();
    assert_eq!(npy::read(&p).unwrap(), Array::F64(f64v.into_dyn()));
    npy::write(&p, &i32v).unwrap();
    assert_eq!(npy::read(&p).unwrap(), Array::I32(i32v.into_dyn()));
    npy::write(&p, &u64v).unwrap();
    assert_eq!(npy::read(&p).unwrap(), Array::U64(u64v.into_dyn()));
    // A non-contiguous view is written in logical C order.
    let t = f32v.view().reversed_axes();
    npy::write(&p, &t).unwrap();
    assert_eq!(npy::read(&p).unwrap(), Array::F32(t.to_owned().into_dyn()));
    // 0-d and empty arrays.
    npy::write(&p, &ndarray::arr0(3.5f32)).unwrap();
    assert_eq!(
        npy::read(&p).unwrap(),
        Array::F32(ndarray::arr0(3.5f32).into_dyn())
    );
    npy::write(&p, &Array3::<u8>::zeros((0, 4, 4))).unwrap();
    assert_eq!(npy::read(&p).unwrap().shape(), &[0, 4, 4]);
}

#[test]
fn rejects_fortran_order_and_unsupported_dtypes() {
    for (name, kind, needle) in [
        ("fortran_2x3.npy", ErrorKind::Unsupported, "Fortran"),
        ("complex64_2.npy", ErrorKind::Unsupported, "complex64"),
    ] {
        let p = fixture(name);
        let e = npy::read(&p).unwrap_err();
        assert_err(&e, kind, &p);
        assert!(e.to_string().contains(needle), "{e}");
    }
    // float16 (what `codedcam dict pack` writes) is widened exactly to f32.
    assert_eq!(
        npy::read(fixture("f16_2.npy")).unwrap(),
        Array::F32(ndarray::arr1(&[1.0f32, 2.0]).into_dyn())
    );
}

#[test]
fn truncated_file_is_a_decoding_error_with_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("orig.npy");
    npy::write(&p, &Array3::<u8>::zeros((40, 16, 16))).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..128 + 1000]).unwrap();
    let e = npy::read(&p).unwrap_err();
    assert_err(&e, ErrorKind::Decoding, &p);
    assert!(
        e.to_string().ends_with(
            "truncated .npy: header says 40*16*16 u8 values (10240 bytes), file holds 1000"
        ),
        "{e}"
    );
    // Cut inside the header.
    std::fs::write(&p, &bytes[..50]).unwrap();
    assert_err(&npy::read(&p).unwrap_err(), ErrorKind::Decoding, &p);
    // Extra bytes after the data.
    let mut longer = bytes.clone();
    longer.extend_from_slice(&[0, 0, 0]);
    std::fs::write(&p, &longer).unwrap();
    assert_err(&npy::read(&p).unwrap_err(), ErrorKind::Decoding, &p);
}

fn with_header(text: &str, data: &[u8]) -> Vec<u8> {
    let mut t = text.to_string();
    while !(10 + t.len() + 1).is_multiple_of(64) {
        t.push(' ');
    }
    t.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(t.len() as u16).to_le_bytes());
    out.extend_from_slice(t.as_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn corrupt_headers_are_decoding_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.npy");
    for text in [
        "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), ", // unterminated dict
        "{'descr': '<f4', 'shape': (2, 3), }",                        // missing key
        "{'descr': '<f4', 'fortran_order': 7, 'shape': (2, 3), }",    // not a bool
        "{'descr': '<f4', 'fortran_order': False, 'shape': (2, -3), }", // negative dimension
        "garbage \u{0} here",
    ] {
        std::fs::write(&p, with_header(text, &[0u8; 24])).unwrap();
        let e = npy::read(&p).unwrap_err();
        assert_err(&e, ErrorKind::Decoding, &p);
    }
    // Wrong magic.
    std::fs::write(&p, b"PK\x03\x04 this is a zip file, not npy").unwrap();
    assert_err(&npy::read(&p).unwrap_err(), ErrorKind::Decoding, &p);
}

/// Deep nesting is refused before npyz's header parser, whose time grows exponentially with the depth, even
/// where a string escape hides it: `\N{...}` (a named character) runs to the next `}`, so the quote after
/// `{{` does not end the string, and the `[` after the next quote are outside any string. A fuzzer found this
/// header (inside a calibration folder): it took the parser minutes.
#[test]
fn nesting_hidden_by_a_string_escape_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("hostile.npy");
    let deep = "[".repeat(120);
    let text =
        format!("{{'descr': '|u1', '\\N{{{{'$9, 8), }}  \"  cr': {deep}'|u1', 'shape': (2, 3), }}");
    assert!(text.contains("\\N{{'$9, 8), }  \"  cr': [[[["), "{text}");
    std::fs::write(&p, with_header(&text, &[0u8; 6])).unwrap();
    let e = npy::read(&p).unwrap_err();
    assert_err(&e, ErrorKind::Decoding, &p);
    // Refused by the nesting check (before the parser, which would have said "corrupt .npy header" after
    // minutes).
    assert!(e.to_string().contains("nest 122 deep"), "{e}");
}

#[test]
fn absurd_shapes_are_limits_errors_without_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("hostile.npy");
    for shape in [
        "(4294967296, 4294967296, 4294967296)", // overflows u64
        "(99999999999999999999999999999999999999999,)",
        "(65536, 65536)", // 2^32 elements > 2^31
        "(1073741824, 5)",
    ] {
        let text = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
        std::fs::write(&p, with_header(&text, &[0u8; 16])).unwrap();
        let e = npy::read(&p).unwrap_err();
        assert_err(&e, ErrorKind::Limits, &p);
    }
}

#[test]
fn nan_in_a_float_video_names_file_and_index() {
    let p = fixture("nan_2x2x2.npy");
    // Reading the array itself works; loading it as a video does not.
    assert!(npy::read(&p).is_ok());
    let e = codedcam_io::load_video(&p, None).unwrap_err();
    assert_err(&e, ErrorKind::Parameter, &p);
    assert!(e.to_string().contains("NaN at index [1, 0, 1]"), "{e}");
}
