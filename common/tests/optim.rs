//! Optimizer behaviour from optimizers.md: evaluation counts, stop rules, accuracy on
//! standard functions, and checkpoint-resume bit identity.

use goodbody_common::checkpoint;
use goodbody_common::optim::{
    BorgOptions, BorgRun, Budget, Method, SearchSpace, SingleOptions, SingleRun, StopReason,
};
use goodbody_common::rng::Rng;

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| (v - 0.3) * (v - 0.3)).sum()
}

fn rosenbrock(x: &[f64]) -> f64 {
    x.windows(2)
        .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
        .sum()
}

/// Four objectives, each a sphere around its own centre (a real trade-off front).
fn four_spheres(x: &[f64]) -> Vec<f64> {
    (0..4)
        .map(|k| {
            x.iter()
                .map(|v| (v - 0.1 * k as f64) * (v - 0.1 * k as f64))
                .sum()
        })
        .collect()
}

const SINGLE: [Method; 5] = [
    Method::RandomSearch,
    Method::GeneratingSetSearch,
    Method::SeparableNes,
    Method::DeRand1Bin,
    Method::AdaptiveDeRand1BinRadiuslimited,
];

fn single(
    method: Method,
    d: usize,
    lo: f64,
    hi: f64,
    budget: Budget,
    seed: u64,
    f: &mut dyn FnMut(&[f64]) -> f64,
) -> SingleRun {
    let space = SearchSpace::uniform_box(d, lo, hi).unwrap();
    SingleRun::new(
        method,
        space,
        SingleOptions {
            budget,
            ..Default::default()
        },
        Rng::seed(seed),
        f,
    )
    .unwrap()
}

#[test]
fn random_search_default_run_is_10001_evaluations() {
    let mut f = |x: &[f64]| sphere(x);
    let mut r = single(
        Method::RandomSearch,
        2,
        -1.0,
        1.0,
        Budget::default(),
        1,
        &mut f,
    );
    assert_eq!(r.run(&mut f), StopReason::MaxSteps);
    assert_eq!((r.steps(), r.evaluations()), (10_001, 10_001));
}

#[test]
fn random_search_with_an_evaluation_budget_makes_one_more() {
    let mut f = |x: &[f64]| sphere(x);
    let mut r = single(
        Method::RandomSearch,
        2,
        -1.0,
        1.0,
        Budget::evals(500),
        1,
        &mut f,
    );
    assert_eq!(r.run(&mut f), StopReason::MaxEvaluations);
    assert_eq!(r.evaluations(), 501);
}

#[test]
fn separable_nes_default_run_at_two_dimensions_is_60006_evaluations() {
    // A function with no exact optimum reachable keeps the delta-fitness rule quiet.
    let mut f = |x: &[f64]| 1.0 + sphere(x);
    let mut r = single(
        Method::SeparableNes,
        2,
        -1.0,
        1.0,
        Budget::default(),
        2,
        &mut f,
    );
    assert_eq!(r.run(&mut f), StopReason::MaxSteps);
    assert_eq!((r.steps(), r.evaluations()), (10_001, 60_006));
}

#[test]
fn generating_set_search_evaluates_once_before_its_first_step() {
    let mut calls = 0;
    let mut f = |x: &[f64]| {
        calls += 1;
        1.0 + sphere(x)
    };
    let mut r = single(
        Method::GeneratingSetSearch,
        2,
        -1.0,
        1.0,
        Budget::default(),
        3,
        &mut f,
    );
    assert_eq!((r.steps(), r.evaluations()), (0, 1));
    let mut g = |x: &[f64]| 1.0 + sphere(x);
    r.step(&mut g);
    assert!(
        (2..=5).contains(&r.evaluations()),
        "one step polls 1 to 2d = 4 directions"
    );
    assert_eq!(r.run(&mut g), StopReason::MaxSteps);
    assert_eq!(r.steps(), 10_001);
}

#[test]
fn de_re_evaluates_targets_until_they_are_replaced() {
    for method in [Method::DeRand1Bin, Method::AdaptiveDeRand1BinRadiuslimited] {
        let mut seen: Vec<Vec<u64>> = Vec::new();
        let mut f = |x: &[f64]| {
            seen.push(x.iter().map(|v| v.to_bits()).collect());
            1.0 + rosenbrock(x)
        };
        let mut r = single(method, 2, -2.0, 2.0, Budget::default(), 4, &mut f);
        assert_eq!(
            r.evaluations(),
            0,
            "the population is not evaluated up front"
        );
        r.step(&mut f);
        assert_eq!(
            r.evaluations(),
            2,
            "the first step evaluates the trial and the NA target"
        );
        for _ in 0..300 {
            r.step(&mut f);
        }
        let evals = r.evaluations();
        assert!(
            evals > 301 && evals <= 602,
            "{method}: 1-2 evaluations per step, got {evals}"
        );
        let mut sorted = seen.clone();
        sorted.sort();
        sorted.dedup();
        assert!(
            sorted.len() < seen.len(),
            "{method}: some original member was evaluated twice"
        );
    }
}

#[test]
fn borg_evaluates_its_population_on_step_one_and_500_evaluations_end_at_501_or_502() {
    for seed in 1..=5 {
        let space = SearchSpace::uniform_box(6, -0.5, 0.5).unwrap();
        let options = BorgOptions {
            budget: Budget::evals(500),
            ..Default::default()
        };
        let mut r = BorgRun::new(space, 4, options, Rng::seed(seed)).unwrap();
        let mut f = |x: &[f64]| four_spheres(x);
        r.step(&mut f);
        assert!(
            (51..=52).contains(&r.evaluations()),
            "50 members plus 1 or 2 children, got {}",
            r.evaluations()
        );
        assert_eq!(r.run(&mut f), StopReason::MaxEvaluations);
        assert!(
            (501..=502).contains(&r.evaluations()),
            "seed {seed}: {}",
            r.evaluations()
        );
        assert!(r.steps() <= 451);
        // Operator probabilities were updated (steps 100, 200, ...) and still sum to 1.
        let p = r.operator_probabilities();
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(
            p.iter().any(|&q| (q - 1.0 / 7.0).abs() > 1e-9),
            "probabilities adapted"
        );
        assert_eq!(
            r.population_size(),
            50,
            "no restart happens within 500 evaluations"
        );
    }
}

/// Best fitness reached by each single-objective method within its default budget.
#[test]
fn single_objective_methods_minimise_standard_functions() {
    // Documented accuracy (default budget MaxSteps = 10,000, 3 seeds, worst seed):
    // sphere 2-D on [-1,1]^2 below 1e-3 for random search, 1e-8 for the others;
    // Rosenbrock 2-D on [-2,2]^2 below 1e-2 for random search, 1e-3 for the others
    // (separable NES is the slowest there: 5e-4 at worst over seeds 1-3).
    for method in SINGLE {
        for seed in 1..=3 {
            let mut f = |x: &[f64]| sphere(x);
            let mut r = single(method, 2, -1.0, 1.0, Budget::default(), seed, &mut f);
            r.run(&mut f);
            let tol = if method == Method::RandomSearch {
                1e-3
            } else {
                1e-8
            };
            let best = r.best().unwrap().1;
            assert!(best < tol, "{method} seed {seed}: sphere best {best}");

            let mut g = |x: &[f64]| rosenbrock(x);
            let mut r = single(method, 2, -2.0, 2.0, Budget::default(), seed, &mut g);
            r.run(&mut g);
            let tol = if method == Method::RandomSearch {
                1e-2
            } else {
                1e-3
            };
            let best = r.best().unwrap().1;
            assert!(best < tol, "{method} seed {seed}: rosenbrock best {best}");
        }
    }
}

#[test]
fn de_and_borg_minimise_six_dimensional_functions() {
    // DE, default budget: 6-D sphere below 1e-6 and 6-D Rosenbrock on [-2,2]^6 below 5.
    for method in [Method::DeRand1Bin, Method::AdaptiveDeRand1BinRadiuslimited] {
        let mut f = |x: &[f64]| sphere(x);
        let mut r = single(method, 6, -1.0, 1.0, Budget::default(), 1, &mut f);
        r.run(&mut f);
        assert!(
            r.best().unwrap().1 < 1e-6,
            "{method}: 6-D sphere {}",
            r.best().unwrap().1
        );
        let mut g = |x: &[f64]| rosenbrock(x);
        let mut r = single(method, 6, -2.0, 2.0, Budget::default(), 1, &mut g);
        r.run(&mut g);
        assert!(
            r.best().unwrap().1 < 5.0,
            "{method}: 6-D rosenbrock {}",
            r.best().unwrap().1
        );
    }
    // Borg as a single-objective optimizer (one objective), default budget:
    // 6-D sphere below 1e-4, 6-D Rosenbrock below 5.
    let space = SearchSpace::uniform_box(6, -1.0, 1.0).unwrap();
    let mut r = BorgRun::new(space, 1, BorgOptions::default(), Rng::seed(1)).unwrap();
    r.run(&mut |x: &[f64]| vec![sphere(x)]);
    let best = r.best().unwrap().1.orig[0];
    assert!(best < 1e-4, "borg 6-D sphere {best}");
    let space = SearchSpace::uniform_box(6, -2.0, 2.0).unwrap();
    let mut r = BorgRun::new(
        space,
        1,
        BorgOptions {
            epsilon: vec![1e-4],
            ..Default::default()
        },
        Rng::seed(1),
    )
    .unwrap();
    r.run(&mut |x: &[f64]| vec![rosenbrock(x)]);
    let best = r.best().unwrap().1.orig[0];
    assert!(best < 5.0, "borg 6-D rosenbrock {best}");
}

/// Runs `steps` steps uninterrupted, and again resuming from a checkpoint after every
/// step in `cuts`; every resumed run must end in exactly the same state.
fn resume_is_bit_identical<T>(
    fresh: impl Fn() -> T,
    step: impl Fn(&mut T),
    steps: usize,
    cuts: &[usize],
) where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
{
    let mut reference = fresh();
    for _ in 0..steps {
        step(&mut reference);
    }
    let want = checkpoint::encode("t", &reference);
    for &cut in cuts {
        let mut run = fresh();
        for _ in 0..cut {
            step(&mut run);
        }
        let bytes = checkpoint::encode("t", &run);
        drop(run);
        let mut resumed: T = checkpoint::decode("t", &bytes).unwrap();
        for _ in cut..steps {
            step(&mut resumed);
        }
        assert_eq!(
            checkpoint::encode("t", &resumed),
            want,
            "resumed after step {cut}"
        );
        assert_eq!(resumed, reference);
    }
}

#[test]
fn every_optimizer_resumes_bit_identically_from_a_checkpoint_after_any_step() {
    let cuts: Vec<usize> = (0..40).chain([57, 99, 150, 199]).collect();
    for method in SINGLE {
        resume_is_bit_identical(
            || {
                single(
                    method,
                    2,
                    -2.0,
                    2.0,
                    Budget::default(),
                    9,
                    &mut |x: &[f64]| rosenbrock(x),
                )
            },
            |r| {
                r.step(&mut |x: &[f64]| rosenbrock(x));
            },
            200,
            &cuts,
        );
    }
    for fix in [false, true] {
        resume_is_bit_identical(
            || {
                let space = SearchSpace::uniform_box(6, -0.5, 0.5).unwrap();
                let options = BorgOptions {
                    fix_transient_slot: fix,
                    ..Default::default()
                };
                BorgRun::new(space, 4, options, Rng::seed(9)).unwrap()
            },
            |r| {
                r.step(&mut |x: &[f64]| four_spheres(x));
            },
            200,
            &cuts,
        );
    }
}

#[test]
fn borg_restarts_when_the_population_ratio_drifts() {
    // A long run with a frequent restart check exercises restart!, which the paper's
    // 500-evaluation runs never reach.
    let space = SearchSpace::uniform_box(3, -1.0, 1.0).unwrap();
    let options = BorgOptions {
        restart_check_period: 50,
        epsilon: vec![0.01],
        ..Default::default()
    };
    let mut r = BorgRun::new(space.clone(), 2, options, Rng::seed(5)).unwrap();
    let mut f = |x: &[f64]| vec![sphere(x), x.iter().map(|v| (v + 0.3) * (v + 0.3)).sum()];
    for _ in 0..400 {
        r.step(&mut f);
    }
    assert!(r.archive().restarts > 0, "a restart happened");
    assert!(r.population_size() >= 50);
    for e in r.archive().frontier() {
        assert!(space.contains(&e.x));
    }
}

#[test]
fn bad_options_are_refused_not_panicked_on() {
    let space = SearchSpace::uniform_box(2, -1.0, 1.0).unwrap();
    let mut f = |x: &[f64]| sphere(x);
    let none = SingleOptions {
        budget: Budget {
            max_steps: 0,
            max_evals: 0,
        },
        ..Default::default()
    };
    assert!(SingleRun::new(
        Method::RandomSearch,
        space.clone(),
        none,
        Rng::seed(1),
        &mut f
    )
    .is_err());
    assert!(SingleRun::new(
        Method::BorgMoea,
        space.clone(),
        SingleOptions::default(),
        Rng::seed(1),
        &mut f
    )
    .is_err());
    let bad_eps = BorgOptions {
        epsilon: vec![0.1, 0.2],
        ..Default::default()
    };
    assert!(BorgRun::new(space.clone(), 4, bad_eps, Rng::seed(1)).is_err());
    let zero_eps = BorgOptions {
        epsilon: vec![0.0],
        ..Default::default()
    };
    assert!(BorgRun::new(space, 4, zero_eps, Rng::seed(1)).is_err());
    assert!(Method::parse("simulated_annealing").is_err());
    for m in Method::ALL {
        assert_eq!(Method::parse(m.name()).unwrap(), m);
        // The serde name is the same name everywhere (campaign files, results, exports).
        assert_eq!(
            serde_json::to_string(&m).unwrap(),
            format!("\"{}\"", m.name())
        );
    }
}
