//! The general model (K environments, 2–4 sensors, explicit wiring): the paper's model as
//! its special case bit for bit, its kernel against its scalar reference for K ≠ 4 and
//! N ≠ 2 on every instruction set, the policy sample, the generalised metrics, and its
//! sweep job resumed from a checkpoint.

use goodbody_common::engine::Engine;
use goodbody_common::general::kernel::{self as gkernel, Trajectory};
use goodbody_common::general::sweep as gsweep;
use goodbody_common::general::{
    self, full_wiring, ring, Model, Synapse, CONTRALATERAL, MAX_SYNAPSES,
};
use goodbody_common::job::{GeneralSweepSpec, JobOutput, JobSpec, JobState};
use goodbody_common::kernel::{self, Isa};
use goodbody_common::rng::Rng;
use goodbody_common::sim::{self, Design, Outcome, Policy, SimParams, State, Stop, Vec2};
use goodbody_common::sweep::{sweep_rows_with, Grid};

fn weights(w: &[f64]) -> [f64; MAX_SYNAPSES] {
    let mut out = [0.0; MAX_SYNAPSES];
    out[..w.len()].copy_from_slice(w);
    out
}

fn unset(n: usize) -> Vec<Outcome> {
    vec![
        Outcome {
            min_distance: f64::NAN,
            success: false,
            steps_executed: 0
        };
        n
    ]
}

fn offset(rng: &mut Rng) -> Vec2 {
    Vec2::new(rng.uniform() - 0.5, rng.uniform() - 0.5)
}

#[test]
fn the_paper_model_is_the_special_case_bit_for_bit() {
    let p = SimParams {
        steps: 4000,
        ..SimParams::reference()
    };
    let model = Model::paper(&p);
    assert!(model.is_paper(&p));
    let mut rng = Rng::seed(7);
    for _ in 0..5 {
        let (l1, l2) = (offset(&mut rng), offset(&mut rng));
        let design = Design::new(l1, l2);
        let policies: Vec<Policy> = (0..60)
            .map(|_| Policy::new(2.0 * rng.uniform() - 1.0, 2.0 * rng.uniform() - 1.0))
            .collect();
        // Scalar reference against scalar reference, every stop rule: the same outcome,
        // steps included.
        for (k, pol) in policies.iter().enumerate().take(12) {
            let start = p.start_states()[k % 4];
            for stop in [Stop::Early, Stop::Exact, Stop::Never] {
                let a = sim::simulate(&design, pol, start, &p, stop);
                let b = general::simulate(&model, &[l1, l2], &[pol.w1, pol.w2], start, &p, stop);
                assert_eq!(
                    (a.min_distance.to_bits(), a.success, a.steps_executed),
                    (b.min_distance.to_bits(), b.success, b.steps_executed),
                    "{pol:?} {stop:?}"
                );
            }
        }
        // The general kernel against the paper kernel, on every instruction set: the same
        // outcomes and the same steps (the same pruning decisions).
        let starts = p.start_states();
        let paper_items: Vec<kernel::Trajectory> = policies
            .iter()
            .flat_map(|&policy| starts.map(|start| kernel::Trajectory { policy, start }))
            .collect();
        let items: Vec<Trajectory> = paper_items
            .iter()
            .map(|t| Trajectory {
                weights: weights(&[t.policy.w1, t.policy.w2]),
                start: t.start,
            })
            .collect();
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            for stop in [Stop::Early, Stop::Exact] {
                let mut a = unset(items.len());
                let mut b = unset(items.len());
                kernel::simulate_batch_with(isa, &design, &p, stop, &paper_items, &mut a);
                gkernel::simulate_batch(isa, &model, &[l1, l2], &p, stop, &items, &mut b);
                for (x, y) in a.iter().zip(&b) {
                    assert_eq!(
                        (x.min_distance.to_bits(), x.success, x.steps_executed),
                        (y.min_distance.to_bits(), y.success, y.steps_executed),
                        "{isa:?} {stop:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn the_general_sweep_of_the_paper_model_is_the_paper_sweep() {
    // The baseline's g exactly (model.md §3), and two other designs' rows and steps.
    let grid = Grid::paper();
    let p = SimParams::reference();
    let model = Model::paper(&p);
    for d in [6552usize, 79, 3000] {
        let design = gsweep::design(&grid, 2, d).unwrap();
        assert_eq!(
            Design::new(design[0], design[1]),
            grid.design(d).unwrap(),
            "design {d}: the paper's indexing"
        );
        let policies = gsweep::policies(&grid, 2, grid.policies());
        let rows = if d == 6552 { 0..121 } else { 40..48 };
        let (paper, paper_steps) = sweep_rows_with(
            Engine::Fast,
            &grid.design(d).unwrap(),
            &grid,
            &p,
            rows.clone(),
        );
        let (ours, our_steps) = gsweep::overlap(
            Isa::detect(),
            &model,
            &design,
            &p,
            &policies[rows.start * 121..rows.end * 121],
        );
        assert_eq!(
            (paper, paper_steps),
            (ours.clone(), our_steps),
            "design {d}"
        );
        if d == 6552 {
            let g = gsweep::g_counts(&ours, 4);
            assert_eq!(g, vec![12811, 146, 336, 1322, 26]);
            assert_eq!(gsweep::learnability(&g), 26.0 / 14641.0);
            assert_eq!(gsweep::interference_resistance(&g), 26.0 / 1830.0);
        }
    }
}

/// Models beyond the paper's: eight environments on a ring, three and four sensors.
fn models() -> Vec<(&'static str, Model)> {
    let paper_starts = SimParams::reference().start_states().to_vec();
    vec![
        (
            "ring of 8, 2 contralateral",
            Model {
                sensors: 2,
                wiring: CONTRALATERAL.to_vec(),
                starts: ring(8, 4.0, std::f64::consts::FRAC_PI_4, 0.0),
            },
        ),
        (
            "3 sensors fully wired, 4 environments",
            Model {
                sensors: 3,
                wiring: full_wiring(3),
                starts: paper_starts.clone(),
            },
        ),
        (
            "4 sensors, 5 synapses, ring of 6 facing the light",
            Model {
                sensors: 4,
                wiring: vec![
                    Synapse {
                        sensor: 3,
                        motor: 0,
                    },
                    Synapse {
                        sensor: 1,
                        motor: 0,
                    },
                    Synapse {
                        sensor: 0,
                        motor: 1,
                    },
                    Synapse {
                        sensor: 2,
                        motor: 1,
                    },
                    Synapse {
                        sensor: 3,
                        motor: 1,
                    },
                ],
                starts: (0..6)
                    .map(|k| {
                        let s = ring(6, 3.0, 0.3, 0.0)[k];
                        State {
                            a: s.y.atan2(s.x) + std::f64::consts::PI,
                            ..s
                        }
                    })
                    .collect(),
            },
        ),
        (
            "2 sensors fully wired, 3 environments",
            Model {
                sensors: 2,
                wiring: full_wiring(2),
                starts: ring(3, 4.0, 0.0, 1.0),
            },
        ),
        // Motor 1 without synapses (it stays 0): the robot only turns circles.
        (
            "2 sensors, one motor driven, 3 environments",
            Model {
                sensors: 2,
                wiring: vec![Synapse {
                    sensor: 0,
                    motor: 1,
                }],
                starts: ring(3, 4.0, 0.0, 1.0),
            },
        ),
    ]
}

#[test]
fn the_kernel_matches_the_scalar_reference_for_other_worlds_and_bodies() {
    let p = SimParams {
        steps: 3000,
        ..SimParams::reference()
    };
    let mut rng = Rng::seed(19);
    for (name, model) in models() {
        model.validate().unwrap();
        assert!(!model.is_paper(&p), "{name}");
        for _ in 0..3 {
            let design: Vec<Vec2> = (0..model.sensors).map(|_| offset(&mut rng)).collect();
            let items: Vec<Trajectory> = (0..90)
                .map(|i| {
                    let w: Vec<f64> = (0..model.weights())
                        .map(|_| 2.0 * rng.uniform() - 1.0)
                        .collect();
                    Trajectory {
                        weights: weights(&w),
                        start: model.starts[i % model.environments()],
                    }
                })
                .collect();
            for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                for stop in [Stop::Early, Stop::Exact] {
                    let mut out = unset(items.len());
                    gkernel::simulate_batch(isa, &model, &design, &p, stop, &items, &mut out);
                    for (t, o) in items.iter().zip(&out) {
                        let r = general::simulate(
                            &model,
                            &design,
                            &t.weights[..model.weights()],
                            t.start,
                            &p,
                            stop,
                        );
                        assert_eq!(
                            (r.success, r.min_distance.to_bits()),
                            (o.success, o.min_distance.to_bits()),
                            "{name} {isa:?} {stop:?} {t:?}"
                        );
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
}

#[test]
fn some_trajectories_of_other_models_succeed_so_the_comparison_means_something() {
    // A body that steers to the light in some environment of each model: the kernel
    // and the reference agree on successes too, not only on failures.
    let p = SimParams::reference();
    let grid = Grid {
        sensor_points: 3,
        weight_points: 11,
    };
    for (name, model) in models() {
        let policies = gsweep::policies(&grid, model.weights(), 400);
        let mut any = 0;
        for d in [
            0,
            4,
            gsweep::designs(&grid, model.sensors) / 3,
            gsweep::designs(&grid, model.sensors) - 2,
        ] {
            let design = gsweep::design(&grid, model.sensors, d).unwrap();
            let fast = gsweep::overlap(Isa::detect(), &model, &design, &p, &policies);
            let reference = gsweep::overlap_reference(&model, &design, &p, &policies);
            assert_eq!(fast.0, reference.0, "{name} design {d}");
            any += fast.0.iter().filter(|&&o| o > 0).count();
        }
        if !name.contains("one motor") {
            assert!(
                any > 0,
                "{name}: no policy solves any environment of the sampled designs"
            );
        }
    }
}

#[test]
fn more_than_two_weights_sample_the_grid_by_the_documented_rule() {
    let grid = Grid {
        sensor_points: 9,
        weight_points: 121,
    };
    let a = gsweep::policies(&grid, 6, 500);
    assert_eq!(
        a,
        gsweep::policies(&grid, 6, 500),
        "a function of its arguments"
    );
    assert_eq!(a.len(), 500);
    let mut r = Rng::seed(gsweep::POLICY_SAMPLE_SEED);
    for w in &a {
        for (k, &v) in w.iter().enumerate() {
            if k < 6 {
                assert_eq!(v, grid.weight_value(r.below(121)));
            } else {
                assert_eq!(v, 0.0);
            }
        }
    }
    // The first 100 of 500 are the 100 asked for alone (a prefix), and values spread.
    assert_eq!(gsweep::policies(&grid, 6, 100)[..], a[..100]);
    let distinct: std::collections::BTreeSet<u64> = a.iter().map(|w| w[0].to_bits()).collect();
    assert!(distinct.len() > 90, "{}", distinct.len());
    // Two weights enumerate the grid in the paper's order.
    let two = gsweep::policies(&grid, 2, grid.policies());
    assert_eq!(two.len(), 14641);
    assert_eq!(
        (two[122][0], two[122][1]),
        (grid.weight_value(1), grid.weight_value(1))
    );
    assert!(gsweep::check_policies(&grid, 2, 100).is_err());
    assert!(gsweep::check_policies(&grid, 6, 0).is_err());
    // Design indexing: sensor 1 most significant, the last sensor least.
    let g3 = Grid {
        sensor_points: 3,
        weight_points: 5,
    };
    assert_eq!(gsweep::designs(&g3, 3), 729);
    let d = gsweep::design(&g3, 3, 81 + 9 + 2).unwrap();
    assert_eq!(d, vec![g3.position(1), g3.position(1), g3.position(2)]);
    assert!(gsweep::design(&g3, 3, 729).is_err());
}

#[test]
fn metrics_count_zero_to_k_environments() {
    let o = [0u8, 8, 8, 3, 1, 0, 8];
    let g = gsweep::g_counts(&o, 8);
    assert_eq!(g, vec![2, 1, 0, 1, 0, 0, 0, 0, 3]);
    assert_eq!(gsweep::learnability(&g), 3.0 / 7.0);
    assert_eq!(gsweep::interference_resistance(&g), 3.0 / 5.0);
    assert_eq!(
        gsweep::interference_resistance(&gsweep::g_counts(&[0, 0], 8)),
        0.0
    );
}

#[test]
fn a_general_sweep_job_resumes_from_its_checkpoint_to_the_same_output() {
    let spec = GeneralSweepSpec {
        design: 300,
        grid: Grid {
            sensor_points: 3,
            weight_points: 7,
        },
        params: SimParams {
            steps: 2000,
            ..SimParams::reference()
        },
        model: Model {
            sensors: 3,
            wiring: full_wiring(3),
            starts: ring(8, 4.0, 0.0, 0.0),
        },
        policies: 2500,
    };
    let job = JobSpec::GeneralSweep(spec.clone());
    job.validate().unwrap();
    let mut whole = JobState::start(&job, 1, "g").unwrap();
    while !whole.step() {}
    let mut part = JobState::start(&job, 1, "g").unwrap();
    part.step();
    let bytes = part.checkpoint();
    let mut resumed = JobState::resume(&job, &bytes).unwrap();
    while !resumed.step() {}
    let (Some(JobOutput::GeneralSweep(a)), Some(JobOutput::GeneralSweep(b))) =
        (whole.output(), resumed.output())
    else {
        panic!()
    };
    assert_eq!(a, b);
    assert_eq!(a.overlap_packed, b.overlap_packed);
    assert_eq!(a.g.len(), 9);
    assert_eq!(a.g.iter().sum::<u64>(), 2500);
    // A checkpoint of another general sweep is refused.
    let other = JobSpec::GeneralSweep(GeneralSweepSpec {
        design: 301,
        ..spec.clone()
    });
    assert!(JobState::resume(&other, &bytes).is_err());
    // Bad models are refused by name.
    let bad = |m: Model| {
        JobSpec::GeneralSweep(GeneralSweepSpec {
            model: m,
            ..spec.clone()
        })
        .validate()
        .unwrap_err()
        .to_string()
    };
    assert!(bad(Model {
        sensors: 5,
        ..spec.model.clone()
    })
    .contains("sensors"));
    assert!(bad(Model {
        wiring: vec![Synapse {
            sensor: 3,
            motor: 0
        }],
        ..spec.model.clone()
    })
    .contains("sensor 4"));
    assert!(bad(Model {
        wiring: vec![
            Synapse {
                sensor: 0,
                motor: 0
            };
            2
        ],
        ..spec.model.clone()
    })
    .contains("twice"));
    assert!(bad(Model {
        starts: vec![State {
            x: 0.0,
            y: 0.0,
            a: 0.0
        }],
        ..spec.model.clone()
    })
    .contains("off the light"));
    assert!(bad(Model {
        starts: ring(16, 4.0, 0.0, 0.0),
        ..spec.model.clone()
    })
    .contains("between 1 and 15"));
    assert!(bad(Model {
        starts: vec![State {
            x: f64::NAN,
            y: 1.0,
            a: 0.0
        }],
        ..spec.model.clone()
    })
    .contains("finite"));
}

#[test]
fn training_the_paper_model_is_the_paper_training_run_bit_for_bit() {
    use goodbody_common::job::training::{Protocol, TrainingJob, TrainingSpec};
    use goodbody_common::job::{GeneralTrainingJob, GeneralTrainingSpec};
    use goodbody_common::optim::{Budget, Method};
    let p = SimParams::reference();
    let grid = Grid::paper();
    // A good design (79) and the baseline, every training method, a short budget, both
    // protocols.
    for (d, seed, protocol) in [
        (79usize, 3u64, Protocol::Prose),
        (6552, 1, Protocol::Prose),
        (79, 3, Protocol::Reference),
        (6552, 2, Protocol::Reference),
    ] {
        for method in [
            Method::RandomSearch,
            Method::GeneratingSetSearch,
            Method::SeparableNes,
            Method::DeRand1Bin,
            Method::AdaptiveDeRand1BinRadiuslimited,
            Method::DeRand2Bin,
        ] {
            let budget = Budget::evals(300);
            let paper = TrainingJob::new(
                TrainingSpec {
                    budget,
                    protocol,
                    ..TrainingSpec::new(grid.design(d).unwrap(), method)
                },
                Rng::seed(seed),
            )
            .unwrap();
            let general = GeneralTrainingJob::new(
                GeneralTrainingSpec {
                    model: Model::paper(&p),
                    design: d,
                    sensor_points: 9,
                    method,
                    budget,
                    params: p,
                    stop_at_success: true,
                    protocol,
                },
                Rng::seed(seed),
            )
            .unwrap();
            let (mut a, mut b) = (paper, general);
            while !a.step() {}
            while !b.step() {}
            let (ra, rb) = (a.result().unwrap(), b.result().unwrap());
            assert_eq!(
                (
                    ra.evaluations,
                    ra.evals_to_success,
                    ra.best_loss.to_bits(),
                    ra.best_weights.to_vec(),
                    &ra.trace,
                    ra.steps,
                    ra.stop_reason,
                    (ra.first_candidate_success, ra.censored_as, &ra.best_log)
                ),
                (
                    rb.evaluations,
                    rb.evals_to_success,
                    rb.best_loss.to_bits(),
                    rb.best_weights.clone(),
                    &rb.trace,
                    rb.steps,
                    rb.stop_reason,
                    (rb.first_candidate_success, rb.censored_as, &rb.best_log)
                ),
                "design {d} {method} {protocol:?}"
            );
        }
    }
}

#[test]
fn training_other_models_is_deterministic_resumable_and_its_success_is_real() {
    use goodbody_common::job::training::Protocol;
    use goodbody_common::job::GeneralTrainingSpec;
    use goodbody_common::optim::{Budget, Method};
    let p = SimParams {
        steps: 4000,
        ..SimParams::reference()
    };
    let mut solved_some = false;
    for (name, model) in models().into_iter().take(3) {
        for (method, protocol) in [
            (Method::RandomSearch, Protocol::Prose),
            (Method::DeRand1Bin, Protocol::Prose),
            (Method::DeRand2Bin, Protocol::Reference),
        ] {
            let spec = GeneralTrainingSpec {
                model: model.clone(),
                design: 4,
                sensor_points: 3,
                method,
                budget: Budget::evals(400),
                params: p,
                stop_at_success: true,
                protocol,
            };
            let job = JobSpec::GeneralTraining {
                seed: 1,
                spec: spec.clone(),
            };
            job.validate().unwrap();
            let mut whole = JobState::start(&job, 5, "t").unwrap();
            while !whole.step() {}
            let mut part = JobState::start(&job, 5, "t").unwrap();
            for _ in 0..3 {
                part.step();
            }
            let mut resumed = JobState::resume(&job, &part.checkpoint()).unwrap();
            while !resumed.step() {}
            let (Some(JobOutput::GeneralTraining(a)), Some(JobOutput::GeneralTraining(b))) =
                (whole.output(), resumed.output())
            else {
                panic!()
            };
            assert_eq!(a, b, "{name} {method}");
            assert_eq!(a.result.best_weights.len(), model.weights());
            // The best weights' loss is what the scalar reference gives them; a success is
            // a candidate the reference says solves every environment.
            let outcomes = general::simulate_all(
                &model,
                &spec.sensors().unwrap(),
                &a.result.best_weights,
                &p,
                Stop::Exact,
            );
            let loss: f64 = outcomes.iter().map(|o| o.min_distance).sum();
            assert_eq!(
                loss.to_bits(),
                a.result.best_loss.to_bits(),
                "{name} {method}"
            );
            if a.result.evals_to_success.is_some() {
                solved_some = true;
                assert!(
                    outcomes.iter().all(|o| o.success),
                    "{name} {method}: the stopping candidate is the best one"
                );
            }
        }
    }
    assert!(
        solved_some,
        "no run succeeded: the success path went untested"
    );
}

#[test]
fn co_optimizing_the_paper_model_is_the_paper_run_bit_for_bit() {
    use goodbody_common::job::coopt::{CooptJob, CooptSpec, Variant};
    use goodbody_common::job::{GeneralCooptJob, GeneralCooptSpec};
    use goodbody_common::optim::Budget;
    let p = SimParams::reference();
    for variant in Variant::ALL {
        let mut paper = CooptSpec::new(variant);
        paper.borg.budget = Budget::evals(if variant == Variant::CooptHomeostasis {
            40
        } else {
            120
        });
        paper.dtw_stride = 25;
        let mut ours = GeneralCooptSpec::new(Model::paper(&p), variant);
        ours.borg = paper.borg.clone();
        ours.dtw_stride = 25;
        let a = CooptJob::new(paper, Rng::seed(4)).unwrap().run_to_end();
        let mut b = GeneralCooptJob::new(ours, Rng::seed(4)).unwrap();
        while !b.step() {}
        let b = b.result().unwrap();
        assert_eq!(a, b, "{variant}");
        assert!(
            !a.dtw.is_empty(),
            "{variant}: the DTW progression was compared"
        );
    }
}

#[test]
fn the_homeostasis_score_of_k_environments_and_n_sensors_generalises_the_papers() {
    let p = SimParams {
        steps: 1500,
        ..SimParams::reference()
    };
    let design = Design::new(Vec2::new(0.5, 0.25), Vec2::new(-0.25, -0.5));
    let policy = Policy::new(0.7, -0.4);
    let paper = goodbody_common::job::coopt::design_dtw(&design, &policy, &p, 3);
    let ours = general::design_dtw(
        &Model::paper(&p),
        &[design.l1, design.l2],
        &[policy.w1, policy.w2],
        &p,
        3,
    );
    assert_eq!(paper.to_bits(), ours.to_bits());
    // Three sensors, eight environments: the mean over sensors of the mean over 28 pairs,
    // from the reference's own traces.
    let model = Model {
        sensors: 3,
        wiring: full_wiring(3),
        starts: ring(8, 4.0, 0.0, 0.0),
    };
    let body = [
        Vec2::new(0.5, 0.5),
        Vec2::new(0.5, 0.0),
        Vec2::new(0.5, -0.5),
    ];
    let w = [0.3, -0.2, 0.9, 0.8, 0.1, -0.6];
    let signals: Vec<Vec<Vec<f64>>> = model
        .starts
        .iter()
        .map(|&s| general::trace_sensors(&model, &body, &w, s, &p, Stop::Exact).1)
        .collect();
    let mut total = 0.0;
    for s in 0..3 {
        let mut sum = 0.0;
        for a in 0..8 {
            for b in a + 1..8 {
                sum += goodbody_common::dtw::dtw_normalized(&signals[a][s], &signals[b][s]);
            }
        }
        total += sum / 28.0;
    }
    assert_eq!(
        (total / 3.0).to_bits(),
        general::design_dtw(&model, &body, &w, &p, 1).to_bits()
    );
    // The traces are the reference's trajectories: their last state's readings match a
    // trajectory's end.
    let (o, r) = general::trace_sensors(&model, &body, &w, model.starts[2], &p, Stop::Exact);
    assert_eq!(
        o,
        general::simulate(&model, &body, &w, model.starts[2], &p, Stop::Exact)
    );
    assert_eq!(r.len(), 3);
    assert!(r.iter().all(|s| s.len() == o.steps_executed as usize + 1));
}

#[test]
fn co_optimizing_other_models_is_deterministic_resumable_and_counts_k_objectives() {
    use goodbody_common::job::coopt::Variant;
    use goodbody_common::job::GeneralCooptSpec;
    use goodbody_common::optim::Budget;
    let p = SimParams {
        steps: 3000,
        ..SimParams::reference()
    };
    let model = Model {
        sensors: 3,
        wiring: full_wiring(3),
        starts: ring(6, 4.0, 0.2, 0.0),
    };
    for variant in Variant::ALL {
        let mut spec = GeneralCooptSpec::new(model.clone(), variant);
        spec.baseline = vec![[0.5, 0.5], [0.5, 0.0], [0.5, -0.5]];
        spec.borg.budget = Budget::evals(if variant == Variant::CooptHomeostasis {
            30
        } else {
            80
        });
        spec.params = p;
        spec.dtw_stride = 20;
        let job = JobSpec::GeneralCoopt {
            seed: 2,
            spec: spec.clone(),
        };
        job.validate().unwrap();
        let mut whole = JobState::start(&job, 1, "c").unwrap();
        while !whole.step() {}
        let mut part = JobState::start(&job, 1, "c").unwrap();
        for _ in 0..4 {
            part.step();
        }
        let mut resumed = JobState::resume(&job, &part.checkpoint()).unwrap();
        while !resumed.step() {}
        let (Some(JobOutput::GeneralCoopt(a)), Some(JobOutput::GeneralCoopt(b))) =
            (whole.output(), resumed.output())
        else {
            panic!()
        };
        assert_eq!(a, b, "{variant}");
        let r = &a.result;
        let genome = if variant == Variant::Baseline { 6 } else { 12 };
        assert_eq!(r.best_genome.len(), genome, "{variant}");
        assert_eq!(
            r.best_objectives.len(),
            6 + usize::from(variant == Variant::CooptHomeostasis),
            "{variant}"
        );
        // The best candidate's objectives are the reference's scores of its decoded genome.
        let (body, w) = spec.decode(&r.best_genome);
        let outcomes = general::simulate_all(&model, &body, &w, &p, Stop::Exact);
        for (o, &v) in outcomes.iter().zip(&r.best_objectives) {
            assert_eq!(o.min_distance.to_bits(), v.to_bits(), "{variant}");
        }
        if variant == Variant::CooptHomeostasis {
            assert_eq!(
                r.best_objectives[6].to_bits(),
                general::design_dtw(&model, &body, &w, &p, 20).to_bits()
            );
        }
        assert!(r.trace.iter().all(|t| t.solved <= 6));
        assert!(!r.dtw.is_empty());
    }
}
