//! The fast kernel against the scalar reference: outcomes, pruning, instruction sets,
//! trajectory order, and sweep fidelity on sampled designs.

use goodbody_common::arithmetic::Arithmetic;
use goodbody_common::engine::Engine;
use goodbody_common::julia_order::Fusion;
use goodbody_common::kernel::{self, Isa, Options, Trajectory};
use goodbody_common::rng::Rng;
use goodbody_common::sim::{Design, Outcome, Policy, SimParams, State, Stop, Vec2};
use goodbody_common::sweep::{sweep_design_with, Grid};

fn empty(n: usize) -> Vec<Outcome> {
    vec![
        Outcome {
            min_distance: f64::NAN,
            success: false,
            steps_executed: 0
        };
        n
    ]
}

/// Random trajectories of a random design (coarse-grid values and arbitrary reals).
fn sample(rng: &mut Rng, n: usize) -> (Design, Vec<Trajectory>) {
    let c = |rng: &mut Rng| rng.uniform() - 0.5;
    let design = Design::new(Vec2::new(c(rng), c(rng)), Vec2::new(c(rng), c(rng)));
    let starts = SimParams::reference().start_states();
    let items = (0..n)
        .map(|k| Trajectory {
            policy: Policy::new(2.0 * rng.uniform() - 1.0, 2.0 * rng.uniform() - 1.0),
            start: starts[k % 4],
        })
        .collect();
    (design, items)
}

/// goodbody's arithmetic, with libm's sine/cosine, and the reference code's order of
/// operations with each of its eight fusion choices.
fn arithmetics() -> Vec<Arithmetic> {
    let mut all = vec![Arithmetic::Goodbody, Arithmetic::Libm];
    all.extend(Fusion::ALL.map(Arithmetic::Julia));
    all
}

/// Runs `items` through the kernel in `arithmetic` and asserts that every trajectory's
/// success and score are the scalar loop's, bit for bit; (scalar, kernel) per trajectory.
fn kernel_against_scalar(
    arithmetic: Arithmetic,
    design: &Design,
    p: &SimParams,
    stop: Stop,
    items: &[Trajectory],
) -> Vec<(Outcome, Outcome)> {
    let mut out = empty(items.len());
    let opts = Options {
        arithmetic,
        ..Options::default()
    };
    kernel::simulate_batch_opts(opts, design, p, stop, items, &mut out);
    items
        .iter()
        .zip(out)
        .map(|(t, o)| {
            let r = arithmetic.simulate(design, &t.policy, t.start, p, stop);
            assert_eq!(
                (r.success, r.min_distance.to_bits()),
                (o.success, o.min_distance.to_bits()),
                "{t:?} {stop:?} {arithmetic:?}"
            );
            (r, o)
        })
        .collect()
}

#[test]
fn outcomes_match_the_reference_trajectory_by_trajectory() {
    // Bit for bit, in every arithmetic (goodbody's, libm's sine/cosine, the reference
    // code's order), early and exact stops.
    let p = SimParams {
        steps: 3000,
        ..SimParams::reference()
    };
    let mut rng = Rng::seed(11);
    for _ in 0..6 {
        let (design, items) = sample(&mut rng, 200);
        for arithmetic in arithmetics() {
            for stop in [Stop::Early, Stop::Exact] {
                for (r, o) in kernel_against_scalar(arithmetic, &design, &p, stop, &items) {
                    if stop == Stop::Early && r.success {
                        assert_eq!(
                            r.steps_executed, o.steps_executed,
                            "a success stops at the same step"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn pruning_never_changes_an_outcome_of_the_baseline_rows() {
    // Full-length trajectories of the baseline, rows chosen across the weight grid,
    // with and without the bound.
    let grid = Grid::paper();
    let p = SimParams::reference();
    let design = Design::baseline();
    let mut pruned = 0;
    for i in [0, 17, 40, 60, 83, 120] {
        let items: Vec<Trajectory> = (0..grid.weight_points)
            .step_by(3)
            .flat_map(|j| {
                p.start_states().map(|start| Trajectory {
                    policy: grid.policy(i, j),
                    start,
                })
            })
            .collect();
        for stop in [Stop::Early, Stop::Exact] {
            let mut out = empty(items.len());
            kernel::simulate_batch(&design, &p, stop, &items, &mut out);
            let mut full = empty(items.len());
            let opts = Options {
                prune: false,
                ..Options::default()
            };
            kernel::simulate_batch_opts(opts, &design, &p, stop, &items, &mut full);
            for ((t, o), r) in items.iter().zip(&out).zip(&full) {
                assert_eq!(r.success, o.success, "{:?} {stop:?}", t.policy);
                assert_eq!(
                    r.min_distance.to_bits(),
                    o.min_distance.to_bits(),
                    "{:?} {stop:?}",
                    t.policy
                );
                pruned += (o.steps_executed < r.steps_executed) as usize;
            }
        }
    }
    assert!(
        pruned > 0,
        "the bound should stop some hopeless trajectories early"
    );
}

#[test]
fn every_instruction_set_and_every_order_gives_the_same_bits() {
    let p = SimParams {
        steps: 2000,
        ..SimParams::reference()
    };
    let mut rng = Rng::seed(5);
    let (design, items) = sample(&mut rng, 333);
    let mut reference = empty(items.len());
    kernel::simulate_batch_with(
        Isa::Baseline,
        &design,
        &p,
        Stop::Exact,
        &items,
        &mut reference,
    );
    for isa in [Isa::Avx2, Isa::Avx512, Isa::detect()] {
        let mut out = empty(items.len());
        kernel::simulate_batch_with(isa, &design, &p, Stop::Exact, &items, &mut out);
        assert_eq!(
            out, reference,
            "{isa:?} (or its fallback) differs from the baseline build"
        );
    }
    // Every lane-group width of every build this CPU runs, on a batch that leaves the
    // last group part-filled for most widths.
    // In goodbody's arithmetic and in the reference code's order (whose fused
    // multiply-adds are instructions on AVX2 and AVX-512 and libm's `fma` on the baseline).
    for arithmetic in [
        Arithmetic::Goodbody,
        Arithmetic::Julia(Fusion::REFERENCE),
        Arithmetic::Julia(Fusion::ALL[7]),
    ] {
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            for &(lanes, _) in isa.lane_widths() {
                for stop in [Stop::Exact, Stop::Early] {
                    let mut want = empty(items.len());
                    let base = Options {
                        isa: Isa::Baseline,
                        arithmetic,
                        ..Options::default()
                    };
                    kernel::simulate_batch_opts(base, &design, &p, stop, &items, &mut want);
                    let mut out = empty(items.len());
                    let opts = Options {
                        isa,
                        lanes,
                        arithmetic,
                        ..Options::default()
                    };
                    kernel::simulate_batch_opts(opts, &design, &p, stop, &items, &mut out);
                    assert_eq!(
                        out,
                        want,
                        "{} with {lanes} lanes, {stop:?}, {arithmetic:?}",
                        isa.name()
                    );
                }
            }
        }
    }
    // Reversed order: each trajectory's outcome is its own business.
    let reversed: Vec<Trajectory> = items.iter().rev().copied().collect();
    let mut out = empty(items.len());
    kernel::simulate_batch(&design, &p, Stop::Exact, &reversed, &mut out);
    out.reverse();
    assert_eq!(out, reference);
    // One at a time.
    for (t, r) in items.iter().zip(&reference).take(20) {
        let mut one = empty(1);
        kernel::simulate_batch(&design, &p, Stop::Exact, std::slice::from_ref(t), &mut one);
        assert_eq!(&one[0], r);
    }
}

#[test]
fn degenerate_starts_and_sensors_on_the_light() {
    let p = SimParams {
        steps: 500,
        ..SimParams::reference()
    };
    let design = Design::baseline();
    let items = [
        // Starts on the light: success before any step.
        Trajectory {
            policy: Policy::new(0.5, 0.5),
            start: State {
                x: 0.0,
                y: 0.0,
                a: 0.0,
            },
        },
        // A sensor exactly on the light: infinite reading, then NaN.
        Trajectory {
            policy: Policy::new(1.0, -1.0),
            start: State {
                x: -0.5,
                y: -0.5,
                a: 0.0,
            },
        },
        Trajectory {
            policy: Policy::new(0.3, 0.2),
            start: State {
                x: f64::NAN,
                y: 0.0,
                a: 0.0,
            },
        },
        Trajectory {
            policy: Policy::new(0.3, 0.2),
            start: State {
                x: 1.0,
                y: 1.0,
                a: 1e9,
            },
        },
    ];
    for arithmetic in arithmetics() {
        for stop in [Stop::Early, Stop::Exact] {
            kernel_against_scalar(arithmetic, &design, &p, stop, &items);
        }
    }
}

#[test]
fn sampled_full_grid_designs_agree_with_the_reference() {
    // Two random designs of the paper's grid (the baseline is checked exactly in
    // baseline.rs); `coordctl verify-kernel` runs the same comparison on many more.
    let grid = Grid::paper();
    let p = SimParams::reference();
    let mut rng = Rng::seed(2026);
    for _ in 0..2 {
        let d = rng.below(grid.designs());
        let design = grid.design(d).unwrap();
        let fast = sweep_design_with(Engine::Fast, &design, &grid, &p);
        let slow = sweep_design_with(Engine::Reference, &design, &grid, &p);
        // Same sine/cosine: the lanes, refill and early stops are exact, so the kernel is
        // the reference, policy for policy.
        assert_eq!(fast.overlap, slow.overlap, "design {d}");
        assert_eq!(fast.g, slow.g, "design {d}");
        // On libm's sine/cosine (another function within one ulp, differing in the last
        // bit of ~1% of calls) a few chaotic policies end differently (measured on 20
        // designs with `coordctl verify-kernel --against reference-libm`).
        let libm = sweep_design_with(Engine::FastLibm, &design, &grid, &p);
        let agree = fast
            .overlap
            .iter()
            .zip(&libm.overlap)
            .filter(|(a, b)| a == b)
            .count();
        assert!(
            agree * 1000 >= grid.policies() * 998,
            "design {d}: {agree} of {} agree",
            grid.policies()
        );
        for k in 0..5 {
            assert!(
                fast.g[k].abs_diff(libm.g[k]) <= 3,
                "design {d}: g = {:?} vs {:?}",
                fast.g,
                libm.g
            );
        }
    }
}
