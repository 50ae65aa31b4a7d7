//! MATLAB v5: agreement with the benchmark's `.npy` files, byte for byte, and bad inputs.

mod common;
use codedcam_io::mat::{MatClass, MatFile};
use codedcam_io::{npy, Array, ErrorKind, Scale};
use common::{assert_err, bench_data};
use ndarray::{s, ArrayD};

fn u8_of(a: Array) -> ArrayD<u8> {
    match a {
        Array::U8(a) => a,
        other => panic!("expected u8, got {:?}", other.dtype()),
    }
}

#[test]
#[ignore = "needs ../shared/data"]
fn scenes_agree_with_npy_exactly() {
    let Some(d) = bench_data() else { return };
    for scene in ["drop", "runner"] {
        let m = MatFile::open(d.join(format!("mat/{scene}.mat"))).unwrap();
        // MATLAB class double, stored as uint8 / uint16 (MATLAB's compaction).
        for v in m.variables() {
            assert_eq!(v.class, MatClass::Double, "{}", v.describe());
        }
        let orig = u8_of(m.load("orig").unwrap());
        assert_eq!(orig.shape(), &[40, 256, 256]);
        assert_eq!(
            orig,
            u8_of(npy::read(d.join(format!("{scene}/orig.npy"))).unwrap()),
            "{scene} orig"
        );
        let mask = u8_of(m.load("mask").unwrap());
        assert_eq!(
            mask,
            u8_of(npy::read(d.join(format!("{scene}/mask.npy"))).unwrap()),
            "{scene} mask"
        );

        // meas: u16 in 0..255 units; meas.npy (f32) is exactly meas_mat as f32 / 255 (f32 division).
        let meas = m.load("meas").unwrap();
        assert_eq!(meas.dtype(), codedcam_io::DType::U16);
        assert_eq!(meas.shape(), &[5, 256, 256]);
        let Array::F32(meas_npy) = npy::read(d.join(format!("{scene}/meas.npy"))).unwrap() else {
            panic!("meas.npy is not f32")
        };
        assert_eq!(meas.to_f32(Scale::Divide(255.0)), meas_npy, "{scene} meas");
        // And it is the forward model of the scene: meas[k] = sum_t mask[t] * orig[8k + t] (in 0..255 units).
        let Array::U16(mu) = &meas else {
            unreachable!()
        };
        for k in 0..5 {
            for (y, x) in [(0, 0), (100, 37), (255, 255), (128, 200)] {
                let sum: u32 = (0..8)
                    .map(|t| mask[[t, y, x]] as u32 * orig[[8 * k + t, y, x]] as u32)
                    .sum();
                assert_eq!(mu[[k, y, x]] as u32, sum, "{scene} meas[{k}, {y}, {x}]");
            }
        }
    }
}

#[test]
#[ignore = "needs ../shared/data"]
fn float_mask_and_shifted_mask() {
    let Some(d) = bench_data() else { return };
    let p = d.join("mat/mask_random_float.mat");
    let m = MatFile::open(&p).unwrap();
    assert_eq!(m.variables()[0].class, MatClass::Single);
    let a = m.load("mask").unwrap();
    assert_eq!(a.dtype(), codedcam_io::DType::F32);
    let mask = a.to_mask(Scale::Raw).unwrap();
    let random = u8_of(npy::read(d.join("masks/random.npy")).unwrap());
    assert_eq!(mask.into_dyn(), random);
    // The loader picks the single variable and checks 0/1.
    assert_eq!(codedcam_io::load_mask(&p, None).unwrap().into_dyn(), random);

    let shift =
        codedcam_io::load_mask(d.join("mat/mask_shift_circular.mat"), Some("mask")).unwrap();
    assert_eq!(shift.dim(), (8, 256, 256));
    let w = 256;
    for t in 0..8 {
        for y in [0, 77, 255] {
            for x in 0..w {
                // Rolled left by t columns: frame t at x is frame 0 at x + t (mod W).
                assert_eq!(
                    shift[[t, y, x]],
                    shift[[0, y, (x + t) % w]],
                    "t={t} y={y} x={x}"
                );
            }
        }
    }
    // Not a trivial check: the frames differ.
    assert_ne!(shift.slice(s![0, .., ..]), shift.slice(s![1, .., ..]));
}

#[test]
#[ignore = "needs ../shared/data"]
fn real_measurements_load_as_u8() {
    let Some(d) = bench_data() else { return };
    let hand = codedcam_io::load_array(d.join("real/meas_hand_cr_10.mat"), None).unwrap();
    assert_eq!(
        (hand.dtype(), hand.shape()),
        (codedcam_io::DType::U8, &[4usize, 512, 512][..])
    );
    let balloon = d.join("real/meas_waterBalloon_cr_10.mat");
    let b = codedcam_io::load_array(&balloon, None).unwrap();
    assert_eq!(
        (b.dtype(), b.shape()),
        (codedcam_io::DType::U8, &[512usize, 512][..])
    );
    let coded = codedcam_io::load_coded(&balloon, None, Scale::Raw).unwrap();
    assert_eq!(coded.dim(), (512, 512));
    assert!(coded.iter().any(|&v| v > 0.0));
    // A 2-D file passed as video says it is 2-D.
    let e = codedcam_io::load_video(&balloon, None).unwrap_err();
    assert_err(&e, ErrorKind::Parameter, &balloon);
    assert!(e.to_string().contains("2-D"), "{e}");
}

#[test]
#[ignore = "needs ../shared/data"]
fn variable_selection_and_listing() {
    let Some(d) = bench_data() else { return };
    let p = d.join("mat/drop.mat");
    // Three 3-D variables: the loader cannot guess and lists them.
    let e = codedcam_io::load_video(&p, None).unwrap_err();
    assert_err(&e, ErrorKind::Parameter, &p);
    assert!(e.to_string().contains("orig (double, 256x256x40)"), "{e}");
    let e = codedcam_io::load_video(&p, Some("nope")).unwrap_err();
    assert_err(&e, ErrorKind::Parameter, &p);
    for name in ["mask", "meas", "orig"] {
        assert!(e.to_string().contains(name), "{e}");
    }
    let v = codedcam_io::load_video(&p, Some("orig")).unwrap();
    let o = u8_of(npy::read(d.join("drop/orig.npy")).unwrap());
    assert_eq!(v.into_dyn(), o.mapv(|x| x as f32 / 255.0));
}

#[test]
#[ignore = "needs ../shared/data"]
fn truncated_and_corrupt_files() {
    let Some(d) = bench_data() else { return };
    let dir = tempfile::tempdir().unwrap();
    let full = std::fs::read(d.join("mat/drop.mat")).unwrap();
    let p = dir.path().join("half.mat");
    for cut in [full.len() / 2, full.len() - 10, 130, 100] {
        std::fs::write(&p, &full[..cut]).unwrap();
        let e = MatFile::open(&p)
            .err()
            .unwrap_or_else(|| panic!("cut at {cut} was accepted"));
        assert_err(&e, ErrorKind::Decoding, &p);
    }
    // Flip bytes inside the first compressed stream.
    let mut bad = full.clone();
    for b in &mut bad[400..420] {
        *b ^= 0x5a;
    }
    std::fs::write(&p, &bad).unwrap();
    assert_err(&MatFile::open(&p).err().unwrap(), ErrorKind::Decoding, &p);
    // Uncompressed file cut in half.
    let float = std::fs::read(d.join("mat/mask_random_float.mat")).unwrap();
    std::fs::write(&p, &float[..float.len() / 2]).unwrap();
    assert_err(&MatFile::open(&p).err().unwrap(), ErrorKind::Decoding, &p);
}

#[test]
fn garbage_and_v73_files() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("garbage.mat");
    let mut rng_bytes: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    std::fs::write(&p, &rng_bytes).unwrap();
    assert_err(&MatFile::open(&p).err().unwrap(), ErrorKind::Decoding, &p);
    // A v5 header followed by garbage.
    let mut h = b"MATLAB 5.0 MAT-file, Platform: test".to_vec();
    h.resize(116, b' ');
    h.extend_from_slice(&[0; 8]);
    h.extend_from_slice(&0x0100u16.to_le_bytes());
    h.extend_from_slice(b"IM");
    h.append(&mut rng_bytes);
    std::fs::write(&p, &h).unwrap();
    assert_err(&MatFile::open(&p).err().unwrap(), ErrorKind::Decoding, &p);
    // A v7.3 header (HDF5 underneath).
    let mut v73 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 .".to_vec();
    v73.resize(116, b' ');
    v73.extend_from_slice(&[0; 8]);
    v73.extend_from_slice(&0x0200u16.to_le_bytes());
    v73.extend_from_slice(b"IM");
    v73.resize(512, 0);
    v73.extend_from_slice(b"\x89HDF\r\n\x1a\n");
    v73.resize(2048, 0);
    let q = dir.path().join("v73.mat");
    std::fs::write(&q, &v73).unwrap();
    let e = codedcam_io::load_video(&q, None).unwrap_err();
    if cfg!(feature = "hdf5") {
        // Read as HDF5, whose superblock is all zeros: corrupt.
        assert_err(&e, ErrorKind::Decoding, &q);
        assert!(e.to_string().contains("v7.3"), "{e}");
    } else {
        assert_err(&e, ErrorKind::Unsupported, &q);
        assert!(e.to_string().contains("feature `hdf5`"), "{e}");
    }
}
