//! `reconstruct` on whole captures: an (N, H, W) stack or a folder of coded images, resumable.

mod common;

use common::{assert_error, codedcam, ok, p};
use ndarray::{s, Array2, Array3};
use std::path::Path;

/// A mask (9, 24, 24) (T = 9 has a built-in dictionary) and a stack of 3 coded images (3, 24, 24) of a built-in scene, in `dir`.
fn capture(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let mut images = Vec::new();
    let mut mask = None;
    for k in 0..3 {
        let sim = dir.join(format!("sim{k}"));
        ok(&codedcam(&[
            "simulate",
            "scene:translate:27x24x24",
            "--shutter",
            "pixel-bump",
            "--frames",
            "9",
            "--start",
            &(9 * k).to_string(),
            "--patch",
            "4",
            "--output",
            p(&sim),
        ]));
        let c =
            codedcam_io::load_coded(sim.join("coded.npy"), None, codedcam_io::Scale::Raw).unwrap();
        images.push(c);
        mask.get_or_insert_with(|| sim.join("mask.npy"));
    }
    let mut stack = Array3::<f32>::zeros((3, 24, 24));
    for (k, c) in images.iter().enumerate() {
        stack.slice_mut(s![k, .., ..]).assign(c);
    }
    let path = dir.join("stack.npy");
    codedcam_io::save_npy(&path, &stack).unwrap();
    (path, mask.unwrap())
}

fn load3(path: &Path) -> Array3<f32> {
    codedcam_io::load_array(path, None)
        .unwrap()
        .to_f32(codedcam_io::Scale::Raw)
        .into_dimensionality()
        .unwrap()
}

const SOLVERS: [&[&str]; 2] = [
    &["--solver", "gap-tv", "--iterations", "15"],
    &["--solver", "omp", "--sparsity", "3"],
];

#[test]
fn stack_videos_are_bitwise_the_per_image_calls() {
    let dir = tempfile::tempdir().unwrap();
    let (stack, mask) = capture(dir.path());
    for solver in SOLVERS {
        let all = dir.path().join("all.npy");
        let per = dir.path().join("per");
        let mut args = vec![
            "reconstruct",
            p(&stack),
            "--mask",
            p(&mask),
            "-q",
            "-o",
            p(&all),
        ];
        args.extend_from_slice(&["--videos-dir", p(&per)]);
        args.extend_from_slice(solver);
        ok(&codedcam(&args));
        let all_v = load3(&all);
        assert_eq!(all_v.dim(), (27, 24, 24));
        for i in 0..3 {
            let one = dir.path().join(format!("one{i}.npy"));
            let idx = i.to_string();
            let mut args = vec![
                "reconstruct",
                p(&stack),
                "--index",
                &idx,
                "--mask",
                p(&mask),
            ];
            args.extend_from_slice(&["-q", "-o", p(&one)]);
            args.extend_from_slice(solver);
            ok(&codedcam(&args));
            let one_v = load3(&one);
            assert_eq!(
                all_v.slice(s![9 * i..9 * (i + 1), .., ..]),
                one_v,
                "{solver:?}, image {i}"
            );
            let folder_v = load3(&per.join(format!("{i:05}")).join("video.npy"));
            assert_eq!(folder_v, one_v, "{solver:?}, --videos-dir image {i}");
        }
        // The images differ (a moving scene): the stack is not one image repeated.
        assert_ne!(
            all_v.slice(s![0..9, .., ..]),
            all_v.slice(s![18..27, .., ..])
        );
        // No work folder is left once the outputs are in place.
        assert!(!dir.path().join("all.npy.partial").exists());
        std::fs::remove_dir_all(&per).unwrap();
    }
}

#[test]
fn a_folder_of_coded_images_is_a_capture_in_name_order() {
    let dir = tempfile::tempdir().unwrap();
    let (stack, mask) = capture(dir.path());
    let st = load3(&stack);
    let folder = dir.path().join("coded");
    std::fs::create_dir(&folder).unwrap();
    // Written out of order, named so that name order is 0, 1, 2; a stray text file is left alone.
    for i in [2usize, 0, 1] {
        let img: Array2<f32> = st.slice(s![i, .., ..]).to_owned();
        codedcam_io::save_npy(folder.join(format!("frame_{i}.npy")), &img).unwrap();
    }
    std::fs::write(folder.join("notes.txt"), "not an image").unwrap();
    let (a, b) = (dir.path().join("a.npy"), dir.path().join("b.npy"));
    let common = [
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "--iterations",
        "10",
        "-q",
    ];
    let mut args = vec!["reconstruct", p(&folder), "--videos-dir"];
    let vids = dir.path().join("vids");
    args.push(p(&vids));
    args.extend_from_slice(&common);
    args.extend_from_slice(&["-o", p(&a)]);
    ok(&codedcam(&args));
    let mut args = vec!["reconstruct", p(&stack), "-o", p(&b)];
    args.extend_from_slice(&common);
    ok(&codedcam(&args));
    assert_eq!(load3(&a), load3(&b));
    assert!(vids.join("frame_1").join("video.npy").is_file());
}

#[test]
fn an_interrupted_capture_resumes_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let (stack, mask) = capture(dir.path());
    let common = [
        "--mask",
        p(&mask),
        "--solver",
        "gap-tv",
        "--iterations",
        "15",
        "-q",
    ];
    let whole = dir.path().join("whole.npy");
    let mut args = vec!["reconstruct", p(&stack), "-o", p(&whole)];
    args.extend_from_slice(&common);
    ok(&codedcam(&args));

    let out = dir.path().join("resumed.npy");
    let work = dir.path().join("resumed.npy.partial");
    let mut args = vec!["reconstruct", p(&stack), "-o", p(&out)];
    args.extend_from_slice(&common);
    // Stopped after 1 image, then after 1 more: no output yet, the finished images kept.
    for done in [1, 2] {
        let mut stopped = args.clone();
        stopped.extend_from_slice(&["--stop-after", "1"]);
        assert_error(&codedcam(&stopped), &["stopped after 1 images"]);
        assert!(!out.exists());
        let kept = (0..3)
            .filter(|i| work.join(format!("{i:05}.npy")).is_file())
            .count();
        assert_eq!(kept, done);
    }
    // A finished image is really reused: change it in the work folder and the output shows the change.
    let first = work.join("00000.npy");
    let mut v = load3(&first);
    v[[0, 0, 0]] = 0.123;
    codedcam_io::save_npy(&first, &v).unwrap();
    let verbose: Vec<&str> = args.iter().copied().filter(|a| *a != "-q").collect();
    let o = codedcam(&verbose);
    ok(&o);
    assert!(common::stderr(&o).contains("resuming: 2 of 3 images already done"));
    let mut resumed = load3(&out);
    assert_eq!(resumed[[0, 0, 0]], 0.123);
    resumed[[0, 0, 0]] = load3(&whole)[[0, 0, 0]];
    assert_eq!(resumed, load3(&whole));
    assert!(!work.exists());
}

#[test]
fn a_work_folder_of_other_settings_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (stack, mask) = capture(dir.path());
    let out = dir.path().join("v.npy");
    let run = |iters: &str, extra: &[&str]| {
        let mut args = vec![
            "reconstruct",
            p(&stack),
            "--mask",
            p(&mask),
            "-q",
            "-o",
            p(&out),
        ];
        args.extend_from_slice(&["--solver", "gap-tv", "--iterations", iters]);
        args.extend_from_slice(extra);
        codedcam(&args)
    };
    assert_error(&run("10", &["--stop-after", "1"]), &["stopped after 1"]);
    let o = run("12", &[]);
    assert_error(&o, &["v.npy.partial", "another run"]);
    assert!(!out.exists());
    // The first settings finish the run.
    ok(&run("10", &[]));
    assert_eq!(load3(&out).dim(), (27, 24, 24));
}

#[test]
fn bad_captures_exit_2_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let (_, mask) = capture(dir.path());
    let out = dir.path().join("out.npy");
    let run = |coded: &Path, extra: &[&str]| {
        let mut args = vec!["reconstruct", p(coded), "--mask", p(&mask), "-o", p(&out)];
        args.extend_from_slice(&["--solver", "gap-tv", "--iterations", "3", "-q"]);
        args.extend_from_slice(extra);
        codedcam(&args)
    };
    // Images of the wrong size.
    let wrong = dir.path().join("wrong.npy");
    codedcam_io::save_npy(&wrong, &Array3::<f32>::zeros((2, 20, 24))).unwrap();
    assert_error(&run(&wrong, &[]), &["CODED", "(2, 20, 24)", "(9, 24, 24)"]);
    // A NaN in the stack.
    let nan = dir.path().join("nan.npy");
    let mut a = Array3::<f32>::zeros((2, 24, 24));
    a[[1, 3, 4]] = f32::NAN;
    codedcam_io::save_npy(&nan, &a).unwrap();
    assert_error(&run(&nan, &[]), &["nan.npy"]);
    // A 4-D array.
    let four = dir.path().join("four.npy");
    codedcam_io::save_npy(&four, &ndarray::Array4::<f32>::zeros((2, 2, 24, 24))).unwrap();
    assert_error(&run(&four, &[]), &["four.npy"]);
    // A folder without images, and one whose images differ in size.
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert_error(&run(&empty, &[]), &["without coded images"]);
    let mixed = dir.path().join("mixed");
    std::fs::create_dir(&mixed).unwrap();
    codedcam_io::save_npy(mixed.join("a.npy"), &Array2::<f32>::zeros((24, 24))).unwrap();
    codedcam_io::save_npy(mixed.join("b.npy"), &Array2::<f32>::zeros((24, 20))).unwrap();
    assert_error(&run(&mixed, &[]), &["differ in size", "b.npy"]);
    // --videos-dir with a single coded image.
    let single = dir.path().join("single.npy");
    codedcam_io::save_npy(&single, &Array2::<f32>::zeros((24, 24))).unwrap();
    let vids = dir.path().join("vids");
    assert_error(
        &run(&single, &["--videos-dir", p(&vids)]),
        &["--videos-dir", "one coded image"],
    );
    assert!(!out.exists() && !vids.exists());
    assert!(!dir.path().join("out.npy.partial").exists());
}
