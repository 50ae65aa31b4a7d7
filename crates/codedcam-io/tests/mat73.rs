//! MATLAB v7.3 (HDF5): files written by h5py in MATLAB's layout, and one written by MATLAB itself, read to
//! exactly the arrays their v5 twins (written by scipy.io.savemat, or MATLAB) read to; broken files are
//! clear errors. The fixtures and the script that made them are in tests/fixtures/ (mat/,
//! make_mat73_fixtures.py). Without the `hdf5` feature, a v7.3 file is an error naming the feature.

mod common;
use codedcam_io::mat::MatFile;
use codedcam_io::ErrorKind;
use common::{assert_err, fixture};

fn mat(name: &str) -> std::path::PathBuf {
    fixture(&format!("mat/{name}"))
}

#[cfg(not(feature = "hdf5"))]
#[test]
fn without_the_feature_v73_is_an_error_naming_it() {
    for name in ["v73_uint8.mat", "matlab74_testdouble_v73.mat"] {
        let p = mat(name);
        let e = MatFile::open(&p)
            .err()
            .expect("v7.3 needs the hdf5 feature");
        assert_err(&e, ErrorKind::Unsupported, &p);
        assert!(e.to_string().contains("`hdf5`"), "{e}");
        let e = codedcam_io::load_video(&p, None).unwrap_err();
        assert_err(&e, ErrorKind::Unsupported, &p);
    }
    // The v5 twins read as before.
    assert!(MatFile::open(mat("v5_uint8.mat")).is_ok());
}

#[test]
fn a_v73_header_without_its_hdf5_part_is_a_truncated_file() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(mat("v73_uint8.mat")).unwrap();
    let p = dir.path().join("cut.mat");
    std::fs::write(&p, &bytes[..300]).unwrap();
    let e = MatFile::open(&p).err().unwrap();
    assert_err(&e, ErrorKind::Decoding, &p);
    assert!(e.to_string().contains("truncated"), "{e}");
}

#[cfg(feature = "hdf5")]
mod with_hdf5 {
    use super::*;
    use codedcam_io::mat::MatClass;
    use codedcam_io::{Array, DType, Scale};

    const CLASSES: [&str; 5] = ["uint8", "uint16", "single", "double", "logical"];

    #[test]
    fn every_class_reads_as_its_v5_twin_compressed_or_not() {
        for class in CLASSES {
            let v5 = MatFile::open(mat(&format!("v5_{class}.mat"))).unwrap();
            for file in [
                format!("v73_{class}.mat"),
                format!("v73_{class}_deflate.mat"),
            ] {
                let m = MatFile::open(mat(&file)).unwrap();
                let mut a: Vec<_> = m.variables().into_iter().cloned().collect();
                let mut b: Vec<_> = v5.variables().into_iter().cloned().collect();
                a.sort_by(|x, y| x.name.cmp(&y.name));
                b.sort_by(|x, y| x.name.cmp(&y.name));
                assert_eq!(a, b, "{file}: listing");
                assert_eq!(a[1].class.name(), class, "{file}");
                for var in ["video", "frame"] {
                    let x = m.load(var).unwrap();
                    let y = v5.load(var).unwrap();
                    assert_eq!(x, y, "{file}: {var}");
                }
                let video = m.load("video").unwrap();
                assert_eq!(
                    video.shape(),
                    &[3, 5, 4],
                    "{file}: (H, W, T) = 5x4x3 is (T, H, W)"
                );
                // `frame` is MATLAB's video(:, :, 2), i.e. frame 1 of the (T, H, W) video.
                let (Ok(v), Ok(f)) = (
                    video.to_video(Scale::Raw),
                    m.load("frame").unwrap().to_coded(Scale::Raw),
                ) else {
                    panic!("{file}: not numeric")
                };
                assert_eq!(v.index_axis(ndarray::Axis(0), 1), f, "{file}");
            }
        }
    }

    #[test]
    fn stored_types_follow_the_class() {
        let want = [
            ("uint8", DType::U8),
            ("uint16", DType::U16),
            ("single", DType::F32),
            ("double", DType::F64),
            ("logical", DType::U8),
        ];
        for (class, dtype) in want {
            let m = MatFile::open(mat(&format!("v73_{class}_deflate.mat"))).unwrap();
            assert_eq!(m.load("video").unwrap().dtype(), dtype, "{class}");
        }
        let m = MatFile::open(mat("v73_logical.mat")).unwrap();
        assert!(m.variables().iter().all(|v| v.class == MatClass::Logical));
    }

    #[test]
    fn a_file_written_by_matlab_reads_as_its_v5_twin() {
        let h5 = MatFile::open(mat("matlab74_testdouble_v73.mat")).unwrap();
        let v5 = MatFile::open(mat("matlab74_testdouble_v5.mat")).unwrap();
        assert_eq!(h5.variables(), v5.variables());
        let a = h5.load("testdouble").unwrap();
        assert_eq!(a, v5.load("testdouble").unwrap());
        let Array::F64(a) = a else {
            panic!("double is f64")
        };
        assert_eq!(a.shape(), &[1, 9]);
        for (k, &v) in a.iter().enumerate() {
            assert!(
                (v - k as f64 * std::f64::consts::FRAC_PI_4).abs() < 1e-15,
                "{k}: {v}"
            );
        }
    }

    #[test]
    fn the_loaders_apply_the_v5_var_rules() {
        for class in ["uint8", "single"] {
            let h5 = mat(&format!("v73_{class}_deflate.mat"));
            let v5 = mat(&format!("v5_{class}.mat"));
            // A video loader picks the one 3-D variable, a coded-image loader the one 2-D variable.
            assert_eq!(
                codedcam_io::load_video(&h5, None).unwrap(),
                codedcam_io::load_video(&v5, None).unwrap()
            );
            let c = codedcam_io::load_coded(&h5, None, Scale::Raw).unwrap();
            assert_eq!(c, codedcam_io::load_coded(&v5, None, Scale::Raw).unwrap());
            assert_eq!(c.dim(), (5, 4));
            // Reading "any" variable from a two-variable file needs a name, and the error lists them.
            let e = codedcam_io::load_array(&h5, None).unwrap_err();
            assert_err(&e, ErrorKind::Parameter, &h5);
            assert!(
                e.to_string().contains("--var") && e.to_string().contains("video ("),
                "{e}"
            );
            assert_eq!(
                codedcam_io::load_array(&h5, Some("frame")).unwrap().shape(),
                &[5, 4]
            );
            let e = codedcam_io::load_array(&h5, Some("nope")).unwrap_err();
            assert!(e.to_string().contains("no variable 'nope'"), "{e}");
        }
        let p = mat("v73_logical_deflate.mat");
        let m = codedcam_io::load_mask(&p, Some("video")).unwrap();
        assert_eq!(
            m,
            codedcam_io::load_mask(mat("v5_logical.mat"), Some("video")).unwrap()
        );
        assert!(m.iter().any(|&v| v == 1) && m.iter().any(|&v| v == 0));
    }

    #[test]
    fn what_cannot_be_loaded_is_listed_and_refused() {
        let p = mat("v73_mixed.mat");
        let m = MatFile::open(&p).unwrap();
        let listed: Vec<String> = m.variables().iter().map(|v| v.describe()).collect();
        assert_eq!(
            listed,
            [
                "e (double, 0x3)",
                "name (char, 1x2)",
                "s (struct, 1x1)",
                "x (double, 1x1)"
            ],
            "MATLAB's #refs# group is not a variable"
        );
        assert_eq!(
            m.load("x").unwrap(),
            Array::F64(ndarray::arr2(&[[2.5]]).into_dyn())
        );
        assert_eq!(m.load("e").unwrap().shape(), &[0, 3]);
        for var in ["s", "name"] {
            let e = m.load(var).unwrap_err();
            assert_err(&e, ErrorKind::Unsupported, &p);
        }
        // Two numeric variables, neither 3-D: a video loader needs --var, and then says what is wrong.
        let e = codedcam_io::load_video(&p, None).unwrap_err();
        assert!(e.to_string().contains("--var"), "{e}");
        let e = codedcam_io::load_video(&p, Some("x")).unwrap_err();
        assert!(e.to_string().contains("2-D"), "{e}");
    }

    #[test]
    fn hostile_files_are_clear_errors() {
        let p = mat("v73_hostile.mat");
        let m = MatFile::open(&p).unwrap();
        let e = m.load("wrong").unwrap_err();
        assert_err(&e, ErrorKind::Decoding, &p);
        assert!(e.to_string().contains("class uint8 but stores f64"), "{e}");
        let e = m.load("badlogical").unwrap_err();
        assert_err(&e, ErrorKind::Decoding, &p);
        assert!(e.to_string().contains("holds 7"), "{e}");
        let e = m.load("strange").unwrap_err();
        assert_err(&e, ErrorKind::Unsupported, &p);
        let e = m.load("huge").unwrap_err();
        assert_err(&e, ErrorKind::Limits, &p);
        let e = codedcam_io::load_video(mat("v73_huge.mat"), None).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Limits, "{e}");

        // Truncated anywhere after the header: the HDF5 library notices, and we say so.
        let dir = tempfile::tempdir().unwrap();
        for src in ["v73_double.mat", "v73_double_deflate.mat"] {
            let bytes = std::fs::read(mat(src)).unwrap();
            for cut in [600, bytes.len() / 2, bytes.len() - 8] {
                let p = dir.path().join(format!("cut_{cut}_{src}"));
                std::fs::write(&p, &bytes[..cut]).unwrap();
                let r = MatFile::open(&p).and_then(|m| m.load("video"));
                let e = r.err().unwrap_or_else(|| panic!("{src} cut at {cut} read"));
                assert_err(&e, ErrorKind::Decoding, &p);
            }
        }
        // Corrupt compressed chunks: flip bytes in the second half, where the deflate streams are.
        let mut bytes = std::fs::read(mat("v73_double_deflate.mat")).unwrap();
        let n = bytes.len();
        for b in &mut bytes[n / 2..n / 2 + 64] {
            *b ^= 0x5a;
        }
        let p = dir.path().join("flipped.mat");
        std::fs::write(&p, &bytes).unwrap();
        if let Err(e) = MatFile::open(&p).and_then(|m| m.load("video").and(m.load("frame"))) {
            assert!(e.to_string().starts_with(&p.display().to_string()), "{e}");
        }
    }
}
