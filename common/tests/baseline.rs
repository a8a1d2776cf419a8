//! The numbers of model.md §3 that the implementation must reproduce exactly.

use goodbody_common::sim::{Design, SimParams};
use goodbody_common::sweep::{sweep_design, Grid};

#[test]
fn baseline_design_reproduces_the_papers_counts() {
    let grid = Grid::paper();
    let design = grid.design(6552).unwrap();
    assert_eq!(design, Design::baseline());
    let r = sweep_design(&design, &grid, &SimParams::reference());
    assert_eq!(r.g, [12811, 146, 336, 1322, 26]);
    assert_eq!(r.m_l, 26.0 / 14641.0);
    assert_eq!(r.m_ci, 26.0 / 1830.0);
    assert!((r.m_l - 0.0018).abs() < 5e-5 && (r.m_ci - 0.0142).abs() < 5e-5);
}
