//! Tables, montages and plots of the studies, checked against independent computations.

use codedcam::experiment::{builtin_scenes, first_frames, montage, plot, StudyScene, Table};
use ndarray::{Array2, Array3};
use rand::{Rng, SeedableRng};

#[test]
fn table_marks_the_best_row_of_each_column_and_bolds_exactly_it() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let (nr, nc) = (7, 5);
    let values: Vec<Vec<Option<f64>>> = (0..nr)
        .map(|_| (0..nc).map(|_| Some(rng.random::<f64>() * 40.0)).collect())
        .collect();
    for higher in [true, false] {
        let t = Table::new(
            "x",
            (0..nr).map(|r| format!("r{r}")).collect(),
            (0..nc).map(|c| format!("c{c}")).collect(),
            values.clone(),
            higher,
        );
        for c in 0..nc {
            let col: Vec<f64> = values.iter().map(|r| r[c].unwrap()).collect();
            let mut best = 0;
            for r in 1..nr {
                if (higher && col[r] > col[best]) || (!higher && col[r] < col[best]) {
                    best = r;
                }
            }
            assert_eq!(t.best[c], Some(best), "column {c}");
        }
        let md = t.to_markdown(3);
        assert_eq!(md.matches("**").count(), 2 * nc);
        for (c, b) in t.best.iter().enumerate() {
            let line = md.lines().nth(2 + b.unwrap()).unwrap();
            let cell = line.split('|').nth(2 + c).unwrap().trim();
            assert_eq!(cell, format!("**{:.3}**", values[b.unwrap()][c].unwrap()));
        }
    }
}

#[test]
fn montage_places_each_tile_at_its_grid_position() {
    let tiles: Vec<Array2<f32>> = (0..5)
        .map(|i| Array2::from_shape_fn((3, 4), |(y, x)| (i * 100 + y * 10 + x) as f32))
        .collect();
    let views: Vec<_> = tiles.iter().map(|t| t.view()).collect();
    let m = montage(&views, 2, 3, 2, -1.0).unwrap();
    assert_eq!(m.dim(), (2 * 3 + 2, 3 * 4 + 2 * 2));
    for (i, t) in tiles.iter().enumerate() {
        let (r, c) = (i / 3, i % 3);
        for ((y, x), v) in t.indexed_iter() {
            assert_eq!(m[[r * 5 + y, c * 6 + x]], *v);
        }
    }
    assert_eq!(m[[3, 0]], -1.0); // gap row
    assert_eq!(m[[7, 15]], -1.0); // missing 6th tile
    assert!(montage(&views, 2, 2, 0, 0.0).is_err());
    let odd = Array2::<f32>::zeros((2, 2));
    assert!(montage(&[tiles[0].view(), odd.view()], 1, 2, 0, 0.0).is_err());
}

#[test]
fn plot_puts_the_extreme_points_near_the_corners_of_the_axes() {
    let img = plot::lines(&[vec![(0.0, 0.0), (10.0, 5.0)]], 100, 200).unwrap();
    // The first point is bottom-left, the last top-right (5 % margins).
    let dark = |y0: usize, y1: usize, x0: usize, x1: usize| {
        (y0..y1).any(|y| (x0..x1).any(|x| img[[y, x]] < 0.5))
    };
    assert!(dark(80, 94, 8, 25));
    assert!(dark(0, 15, 180, 200));
    assert!(!dark(0, 15, 8, 25)); // top-left is empty
    assert!(plot::lines(&[vec![(f64::NAN, 1.0)]], 100, 200).is_err());
}

#[test]
fn builtin_scenes_avoid_the_dictionary_training_seeds_and_first_frames_checks_lengths() {
    let s = builtin_scenes(4, 5, 12).unwrap();
    assert!(s
        .iter()
        .all(|s| !["-1", "-2", "-3"].iter().any(|k| s.name.ends_with(k))));
    let names: std::collections::HashSet<_> = s.iter().map(|s| &s.name).collect();
    assert_eq!(names.len(), 4);
    let v = Array3::from_shape_fn((6, 9, 9), |(t, y, x)| (t + y + x) as f32 / 30.0);
    let scene = StudyScene {
        name: "v".into(),
        video: v.clone(),
    };
    assert_eq!(
        first_frames(&scene, 4, 7).unwrap(),
        v.slice(ndarray::s![..4, .., ..])
    );
    let e = first_frames(&scene, 7, 7).unwrap_err();
    assert!(e.to_string().contains("at least 7 frames"), "{e}");
    match e {
        codedcam::Error::Shape { got, .. } => assert_eq!(got, vec![6, 9, 9]),
        other => panic!("expected a shape error, got {other:?}"),
    }
    assert!(first_frames(&scene, 4, 10).is_err());
}
