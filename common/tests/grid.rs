//! Grids and design indexing (model.md §2).

use goodbody_common::sim::{Design, Vec2};
use goodbody_common::sweep::{g_counts, interference_resistance, learnability, Grid};

#[test]
fn design_index_round_trips_on_the_paper_grid() {
    let grid = Grid::paper();
    assert_eq!(grid.designs(), 6561);
    for index in 0..grid.designs() {
        let d = grid.design(index).unwrap();
        assert_eq!(grid.design_index(&d), Some(index));
        let m = grid.mirror_index(index).unwrap();
        assert_eq!(grid.mirror_index(m), Some(index));
    }
    assert!(grid.design(6561).is_err());
}

#[test]
fn indexing_is_x_major_and_zero_based() {
    let grid = Grid::paper();
    assert_eq!(grid.position(0), Vec2::new(-0.5, -0.5));
    assert_eq!(grid.position(1), Vec2::new(-0.5, -0.375));
    assert_eq!(grid.position(9), Vec2::new(-0.375, -0.5));
    assert_eq!(grid.design(6552).unwrap(), Design::baseline());
    let quick = Grid::new(3, 21).unwrap();
    assert_eq!(quick.designs(), 81);
    assert_eq!(quick.design_index(&Design::baseline()), Some(78));
    for index in 0..quick.designs() {
        assert_eq!(
            quick.design_index(&quick.design(index).unwrap()),
            Some(index)
        );
    }
}

#[test]
fn grids_are_evenly_spaced_symmetric_and_exact_at_the_ends() {
    let g = Grid::paper();
    let w: Vec<f64> = (0..121).map(|i| g.weight_value(i)).collect();
    assert_eq!((w[0], w[60], w[120]), (-1.0, 0.0, 1.0));
    for i in 0..121 {
        assert_eq!(w[i], -w[120 - i]);
        assert!((w[i] - (-1.0 + i as f64 / 60.0)).abs() < 1e-15);
    }
    let s: Vec<f64> = (0..9).map(|i| g.sensor_value(i)).collect();
    assert_eq!(
        s,
        vec![-0.5, -0.375, -0.25, -0.125, 0.0, 0.125, 0.25, 0.375, 0.5]
    );
}

#[test]
fn metrics_follow_their_definitions() {
    let g = g_counts(&[0, 0, 1, 4, 4, 2, 3, 0]);
    assert_eq!(g, [3, 1, 1, 1, 2]);
    assert_eq!(learnability(&g), 2.0 / 8.0);
    assert_eq!(interference_resistance(&g), 2.0 / 5.0);
    let none = g_counts(&[0; 9]);
    assert_eq!(
        (learnability(&none), interference_resistance(&none)),
        (0.0, 0.0)
    );
}

#[test]
fn bad_grids_are_rejected() {
    assert!(Grid::new(0, 121).is_err());
    assert!(Grid::new(9, 1).is_err());
    assert!(Grid::new(9, 10_000_000).is_err());
}
