//! Properties that would catch a wrong model (model.md §1–2).

use goodbody_common::engine::Engine;
use goodbody_common::sim::{
    self, mirror_environment, Design, Policy, SimParams, State, Stop, Vec2,
};
use goodbody_common::sweep::{sweep_design, sweep_design_with, Grid, Symmetry};

fn v(x: f64, y: f64) -> Vec2 {
    Vec2::new(x, y)
}

#[test]
fn coincident_sensors_never_learn() {
    let grid = Grid::new(9, 15).unwrap();
    for p in [v(0.5, 0.5), v(0.0, 0.0), v(-0.25, 0.375), v(0.5, -0.125)] {
        let r = sweep_design(&Design::new(p, p), &grid, &SimParams::reference());
        assert_eq!(r.g[4], 0, "design with both sensors at {p:?}");
        assert_eq!(
            (r.m_l, r.m_ci),
            (0.0, 0.0),
            "design with both sensors at {p:?}"
        );
    }
}

#[test]
fn mirror_symmetry_is_exact() {
    // An odd weight grid is symmetric about 0, so swapping w1 and w2 maps the grid to itself.
    let grid = Grid::new(9, 21).unwrap();
    let params = SimParams::reference();
    let mut nontrivial = 0;
    for index in [6552usize, 3, 1000, 2345, 4100, 5000, 6000, 777] {
        let d = grid.design(index).unwrap();
        let m = grid.mirror_index(index).unwrap();
        assert_eq!(grid.design(m).unwrap(), d.mirror());
        let direct = sweep_design(&d, &grid, &params);
        let mirrored = sweep_design(&d.mirror(), &grid, &params);
        assert_eq!(direct.g, mirrored.g, "design {index} and its mirror {m}");
        assert_eq!(
            Symmetry::Mirror.sweep(&direct).overlap,
            mirrored.overlap,
            "design {index} and its mirror {m}"
        );
        nontrivial += (direct.g[0] as usize != grid.policies()) as usize;
    }
    assert!(
        nontrivial >= 3,
        "the symmetry test must cover designs that solve something"
    );
}

#[test]
fn mirror_symmetry_holds_for_single_trajectories_bit_for_bit() {
    let params = SimParams::reference();
    let d = Design::new(v(0.375, 0.25), v(-0.125, -0.5));
    let starts = params.start_states();
    for (w1, w2) in [(0.3, -0.7), (1.0, 0.25), (-0.45, -0.95)] {
        for k in 0..4 {
            let a = sim::simulate(&d, &Policy::new(w1, w2), starts[k], &params, Stop::Never);
            let b = sim::simulate(
                &d.mirror(),
                &Policy::new(w2, w1),
                starts[mirror_environment(k)],
                &params,
                Stop::Never,
            );
            assert_eq!(a.min_distance.to_bits(), b.min_distance.to_bits());
        }
    }
}

const ALL_SYMMETRIES: [Symmetry; 3] = [
    Symmetry::Mirror,
    Symmetry::Negation,
    Symmetry::MirrorNegation,
];

#[test]
fn every_symmetry_maps_whole_trajectories_bit_for_bit() {
    // Every kept state and both sensor readings, not only the score: the image's state is
    // the original's reflected (x-axis mirror: (x, -y, -a); half turn: (-x, -y, a)).
    let params = SimParams {
        steps: 3000,
        ..SimParams::reference()
    };
    let starts = params.start_states();
    let designs = [
        Design::new(v(0.375, 0.25), v(-0.125, -0.5)),
        Design::new(v(-0.5, -0.5), v(0.5, 0.375)),
        Design::baseline(),
    ];
    for d in designs {
        for (w1, w2) in [(0.3, -0.7), (1.0, 0.25), (-0.45, -0.95), (0.6, 0.6)] {
            let p = Policy::new(w1, w2);
            for sym in ALL_SYMMETRIES {
                for k in 0..4 {
                    let (oa, a) = sim::trace(&d, &p, starts[k], &params, Stop::Never);
                    let (ob, b) = sim::trace(
                        &sym.design(&d),
                        &sym.policy(&p),
                        starts[sym.environment(k)],
                        &params,
                        Stop::Never,
                    );
                    assert_eq!(a.len(), b.len());
                    assert_eq!(
                        oa.min_distance.to_bits(),
                        ob.min_distance.to_bits(),
                        "{sym:?} {d:?} {p:?} env {k}"
                    );
                    for (pa, pb) in a.iter().zip(&b) {
                        let (sa, sb) = (pa.state, pb.state);
                        let expected = match sym {
                            Symmetry::Mirror => [sa.x, -sa.y, -sa.a],
                            Symmetry::Negation => [-sa.x, -sa.y, sa.a],
                            Symmetry::MirrorNegation => [-sa.x, sa.y, -sa.a],
                        };
                        // Bit for bit, but for the sign of a zero heading (the start's 0 mirrors to -0).
                        let same =
                            |a: f64, b: f64| a.to_bits() == b.to_bits() || (a == 0.0 && b == 0.0);
                        let got = [sb.x, sb.y, sb.a];
                        assert!(
                            (0..3).all(|c| same(expected[c], got[c])),
                            "{sym:?} {d:?} {p:?} env {k}: {expected:?} against {got:?}"
                        );
                        // Mirror and negation swap the sensors; both together keep them.
                        let sensors = if sym == Symmetry::MirrorNegation {
                            pa.sensors
                        } else {
                            [pa.sensors[1], pa.sensors[0]]
                        };
                        assert_eq!(sensors.map(f64::to_bits), pb.sensors.map(f64::to_bits));
                    }
                }
            }
        }
    }
}

#[test]
fn every_symmetry_is_exact_on_whole_sweeps_with_both_engines() {
    let grid = Grid::new(9, 21).unwrap();
    let params = SimParams {
        steps: 4000,
        ..SimParams::reference()
    };
    let mut nontrivial = 0;
    for index in [6552usize, 79, 3001, 1234, 2345, 702] {
        let d = grid.design(index).unwrap();
        let direct = sweep_design(&d, &grid, &params);
        nontrivial += (direct.g[0] as usize != grid.policies()) as usize;
        for sym in ALL_SYMMETRIES {
            let m = grid.symmetric_index(index, sym).unwrap();
            assert_eq!(grid.design(m).unwrap(), sym.design(&d));
            for engine in [Engine::Fast, Engine::Reference] {
                let image = sweep_design_with(engine, &sym.design(&d), &grid, &params);
                assert_eq!(
                    direct.g, image.g,
                    "design {index} and its image {m} under {sym:?} ({engine:?})"
                );
                assert_eq!(
                    sym.sweep(&direct).overlap,
                    image.overlap,
                    "design {index} and {m} under {sym:?} ({engine:?})"
                );
            }
        }
    }
    assert!(
        nontrivial >= 3,
        "the symmetry test must cover designs that solve something"
    );
}

#[test]
fn the_issue_s_measured_partners_are_orbit_mates() {
    // Design 3001 and (0.5, 0)/(0, 0.375); 1234 and (0.25, 0.375)/(0.375, -0.25); 79 and 161.
    let grid = Grid::paper();
    let mates = |i: usize| {
        grid.orbit(i, &Symmetry::group(true, true))
            .into_iter()
            .map(|(_, m)| m)
            .collect::<Vec<_>>()
    };
    let find = |l1: Vec2, l2: Vec2| grid.design_index(&Design::new(l1, l2)).unwrap();
    assert!(mates(3001).contains(&find(v(0.5, 0.0), v(0.0, 0.375))));
    assert!(mates(1234).contains(&find(v(0.25, 0.375), v(0.375, -0.25))));
    assert!(mates(79).contains(&161));
    assert_eq!(mates(79).len(), 3);
}

#[test]
fn sensor_exactly_on_the_light_follows_the_nan_rules() {
    let params = SimParams::reference();
    // Sensor 1 half a unit ahead of a robot standing half a unit behind the light: s1 = inf.
    let d = Design::new(v(0.5, 0.0), v(0.0, 0.5));
    let start = State {
        x: -0.5,
        y: 0.0,
        a: 0.0,
    };
    assert_eq!(sim::sensor_values(&d, &start)[0], f64::INFINITY);
    for w2 in [0.0, 0.5, -1.0] {
        for stop in [Stop::Early, Stop::Exact, Stop::Never] {
            let o = sim::simulate(&d, &Policy::new(0.5, w2), start, &params, stop);
            assert!(
                !o.min_distance.is_nan(),
                "a NaN distance never becomes the minimum"
            );
            assert_eq!(
                o.min_distance, 0.5,
                "w2={w2} {stop:?}: only the finite start state counts"
            );
            assert!(!o.success);
            if stop != Stop::Never {
                assert!(
                    o.steps_executed <= 2,
                    "a non-finite state stops the trajectory ({w2}, {stop:?})"
                );
            }
        }
    }
    let (o, points) = sim::trace(&d, &Policy::new(0.5, 0.0), start, &params, Stop::Exact);
    assert_eq!(points.len() as u32, o.steps_executed + 1);
    assert!(!points.last().unwrap().state.is_finite());
}

#[test]
fn early_stop_never_changes_an_outcome() {
    let grid = Grid::new(9, 13).unwrap();
    let params = SimParams::reference();
    let mut successes = 0;
    for index in [6552usize, 2500, 4242] {
        let d = grid.design(index).unwrap();
        for i in 0..grid.weight_points {
            for j in 0..grid.weight_points {
                let p = grid.policy(i, j);
                for start in params.start_states() {
                    let early = sim::simulate(&d, &p, start, &params, Stop::Early);
                    let full = sim::simulate(&d, &p, start, &params, Stop::Never);
                    let exact = sim::simulate(&d, &p, start, &params, Stop::Exact);
                    assert_eq!(early.success, full.success);
                    assert_eq!(exact.min_distance.to_bits(), full.min_distance.to_bits());
                    if !full.success {
                        assert_eq!(early.min_distance.to_bits(), full.min_distance.to_bits());
                    }
                    successes += full.success as usize;
                }
            }
        }
    }
    assert!(
        successes > 0,
        "the sample must include successful trajectories"
    );
}

#[test]
fn trace_agrees_with_simulate() {
    let params = SimParams::reference();
    let d = Design::baseline();
    for p in [Policy::new(1.0, 1.0), Policy::new(-0.3, 0.8)] {
        for start in params.start_states() {
            for stop in [Stop::Early, Stop::Never] {
                let o = sim::simulate(&d, &p, start, &params, stop);
                let (t, points) = sim::trace(&d, &p, start, &params, stop);
                assert_eq!(o, t);
                assert_eq!(points.len() as u32, t.steps_executed + 1);
                assert_eq!(points[0].state, start);
                let best = points
                    .iter()
                    .map(|q| q.state.distance())
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(best, t.min_distance);
                assert_eq!(points[1].sensors, sim::sensor_values(&d, &points[1].state));
            }
        }
    }
}

#[test]
fn start_states_are_the_four_corners_at_four_metres() {
    let s = SimParams::reference().start_states();
    let l = 4.0 / 2f64.sqrt();
    assert_eq!(
        s.map(|q| (q.x, q.y, q.a)),
        [(l, l, 0.0), (l, -l, 0.0), (-l, -l, 0.0), (-l, l, 0.0)]
    );
    for q in s {
        assert!((q.distance() - 4.0).abs() < 1e-12);
    }
}

#[test]
fn presets_carry_the_documented_values() {
    let r = SimParams::reference();
    assert_eq!((r.dt, r.steps, r.success_radius), (0.05, 10_000, 0.075));
    let p = SimParams::paper_prose();
    assert_eq!((p.dt, p.steps), (0.1, 100_000));
    assert!(SimParams { dt: 0.0, ..r }.validate().is_err());
    assert!(SimParams { dt: f64::NAN, ..r }.validate().is_err());
    assert!(SimParams { steps: 0, ..r }.validate().is_err());
}

#[test]
fn euler_step_is_forward_euler_of_the_contralateral_model() {
    let d = Design::new(v(0.25, 0.5), v(0.5, -0.125));
    let p = Policy::new(0.7, -0.4);
    let s = State {
        x: 1.5,
        y: -0.75,
        a: 0.3,
    };
    let (sn, cs) = s.a.sin_cos();
    let p1 = (s.x + cs * 0.25 - sn * 0.5, s.y + sn * 0.25 + cs * 0.5);
    let p2 = (s.x + cs * 0.5 + sn * 0.125, s.y + sn * 0.5 - cs * 0.125);
    let s1 = 1.0 / (p1.0 * p1.0 + p1.1 * p1.1);
    let s2 = 1.0 / (p2.0 * p2.0 + p2.1 * p2.1);
    let (m1, m2) = (0.7 * s2, -0.4 * s1);
    let vel = (m1 + m2) / 2.0;
    let n = sim::euler_step(&d, &p, &s, 0.05);
    assert!((n.x - (s.x + 0.05 * vel * cs)).abs() < 1e-15);
    assert!((n.y - (s.y + 0.05 * vel * sn)).abs() < 1e-15);
    assert!((n.a - (s.a + 0.05 * (m2 - m1))).abs() < 1e-15);
}
