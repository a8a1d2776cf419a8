//! `coordctl train` and `coordctl coopt` run as processes, with the contract's JSON.

use goodbody_test_support::{json, run};

const COORDCTL: &str = env!("CARGO_BIN_EXE_coordctl");

#[test]
fn train_on_coincident_sensors_is_censored_after_10001_evaluations() {
    let v = json(&run(
        COORDCTL,
        &[
            "train",
            "--l1",
            "0,0",
            "--l2",
            "0,0",
            "--method",
            "random_search",
            "--seed",
            "1",
            "--protocol",
            "prose",
            "--json",
        ],
    ));
    assert_eq!(v["evaluations"], 10001);
    assert_eq!(v["censored"], true);
    assert!(v["evals_to_success"].is_null());
    assert!(
        v.get("censored_as").is_none(),
        "the prose result has its old form: {v}"
    );
    assert!(v["best_loss"].as_f64().unwrap() > 0.0);
    assert_eq!(v["best_weights"].as_array().unwrap().len(), 2);
    assert!(v["trace"].is_array());
}

/// The default protocol is the reference code's: 501 evaluations, counted as 500.
#[test]
fn train_defaults_to_the_reference_protocol() {
    let v = json(&run(
        COORDCTL,
        &[
            "train",
            "--l1",
            "0,0",
            "--l2",
            "0,0",
            "--method",
            "de_rand_2_bin",
            "--seed",
            "1",
            "--json",
        ],
    ));
    let evals = v["evaluations"].as_u64().unwrap();
    assert!((501..=502).contains(&evals), "{v}");
    assert_eq!(v["censored_as"], 500);
    assert!(v["identity"]
        .as_str()
        .unwrap()
        .ends_with("/de_rand_2_bin/seed=1/reference"));
    assert!(!v["best_log"].as_array().unwrap().is_empty());
}

#[test]
fn coopt_reports_501_or_502_evaluations_and_a_six_value_genome() {
    let v = json(&run(
        COORDCTL,
        &[
            "coopt",
            "--variant",
            "coopt",
            "--seed",
            "1",
            "--json",
            "--dtw-stride",
            "25",
        ],
    ));
    let evals = v["evaluations"].as_u64().unwrap();
    assert!((501..=502).contains(&evals), "{evals}");
    assert_eq!(v["best_genome"].as_array().unwrap().len(), 6);
    assert_eq!(
        v["censored"].as_bool().unwrap(),
        v["evals_to_success"].is_null()
    );
    assert!(!v["trace"].as_array().unwrap().is_empty());
    assert!(!v["dtw"].as_array().unwrap().is_empty());
    let again = json(&run(
        COORDCTL,
        &[
            "coopt",
            "--variant",
            "coopt",
            "--seed",
            "1",
            "--json",
            "--dtw-stride",
            "25",
        ],
    ));
    assert_eq!(v, again, "the same seed gives the same run");
}

#[test]
fn the_homeostasis_variant_has_a_fifth_objective_and_records_its_stride() {
    let v = json(&run(
        COORDCTL,
        &[
            "coopt",
            "--variant",
            "coopt_homeostasis",
            "--seed",
            "1",
            "--json",
            "--dtw-stride",
            "25",
        ],
    ));
    assert_eq!(v["best_objectives"].as_array().unwrap().len(), 5, "{v}");
    assert_eq!(v["best_genome"].as_array().unwrap().len(), 6);
    assert_eq!(v["dtw_stride"], 25);
    let evals = v["evaluations"].as_u64().unwrap();
    assert!((501..=502).contains(&evals), "{evals}");
    let plain = json(&run(
        COORDCTL,
        &[
            "coopt",
            "--variant",
            "coopt",
            "--seed",
            "1",
            "--json",
            "--dtw-stride",
            "25",
        ],
    ));
    assert_eq!(
        plain["best_objectives"].as_array().unwrap().len(),
        4,
        "{plain}"
    );
}

#[test]
fn baseline_coopt_has_a_two_value_genome() {
    let v = json(&run(
        COORDCTL,
        &[
            "coopt",
            "--variant",
            "baseline",
            "--seed",
            "2",
            "--json",
            "--no-dtw",
        ],
    ));
    assert_eq!(v["best_genome"].as_array().unwrap().len(), 2);
    assert!(v["dtw"].as_array().unwrap().is_empty());
}

#[test]
fn unknown_methods_and_variants_are_refused_by_name() {
    for (args, needle) in [
        (
            vec![
                "train",
                "--l1",
                "0,0",
                "--l2",
                "0,0",
                "--method",
                "annealing",
                "--seed",
                "1",
            ],
            "annealing",
        ),
        (
            vec![
                "train",
                "--l1",
                "0,0",
                "--l2",
                "0,0",
                "--method",
                "borg_moea",
                "--seed",
                "1",
            ],
            "coopt",
        ),
        (
            vec![
                "train",
                "--l1",
                "0,0",
                "--l2",
                "0,0",
                "--method",
                "random_search",
                "--seed",
                "x",
            ],
            "--seed",
        ),
        (
            vec![
                "train",
                "--l1",
                "0,0",
                "--l2",
                "0,0",
                "--method",
                "random_search",
                "--seed",
                "1",
                "--max-steps",
                "0",
            ],
            "max-steps",
        ),
        (vec!["coopt", "--variant", "both", "--seed", "1"], "both"),
        (
            vec![
                "coopt",
                "--variant",
                "coopt",
                "--seed",
                "1",
                "--dtw-stride",
                "0",
            ],
            "dtw-stride",
        ),
    ] {
        let out = run(COORDCTL, &args);
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"));
    }
}

#[test]
fn bench_pushes_every_job_through_grpc_and_sqlite_closed_loop_and_paced() {
    let v = json(&run(
        COORDCTL,
        &["bench", "--jobs", "300", "--workers", "8", "--json"],
    ));
    assert_eq!(v["jobs"], 300);
    assert_eq!(v["workers"], 8);
    assert!(v["completions_per_s"].as_f64().unwrap() > 0.0);
    let (p50, p99) = (
        v["rpc_p50_ms"].as_f64().unwrap(),
        v["rpc_p99_ms"].as_f64().unwrap(),
    );
    assert!(p50 > 0.0 && p50 <= p99, "{p50} {p99}");
    // Paced: 300 jobs offered at 600/s take about half a second, never much less.
    let v = json(&run(
        COORDCTL,
        &[
            "bench",
            "--jobs",
            "300",
            "--workers",
            "4",
            "--batch",
            "2",
            "--rate",
            "600",
            "--json",
        ],
    ));
    assert_eq!(v["jobs"], 300);
    assert_eq!(v["offered_per_s"], 600.0);
    assert!(v["elapsed_s"].as_f64().unwrap() >= 0.45, "{v}");
}

#[test]
fn bench_refuses_impossible_settings_by_name() {
    for (flag, value) in [
        ("--rate", "NaN"),
        ("--rate", "-1"),
        ("--workers", "0"),
        ("--batch", "0"),
        ("--jobs", "0"),
    ] {
        let out = run(COORDCTL, &["bench", &format!("{flag}={value}")]);
        assert!(!out.status.success(), "{flag} {value} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(flag), "{flag} {value}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn train_gives_the_same_run_batched_or_one_at_a_time_on_every_instruction_set() {
    let train = |extra: &[&str]| {
        let mut args = vec![
            "train",
            "--l1",
            "0.5,0.5",
            "--l2",
            "0.5,-0.5",
            "--method",
            "random_search",
            "--seed",
            "2",
            "--max-steps",
            "40",
            "--json",
        ];
        args.extend_from_slice(extra);
        json(&run(COORDCTL, &args))
    };
    let mut one = train(&["--batch", "1"]);
    assert_eq!(one["scoring"]["scored_ahead"], 0, "{one}");
    one["scoring"] = serde_json::Value::Null;
    for extra in [
        &[][..],
        &["--batch", "7"],
        &["--isa", "baseline"],
        &["--isa", "baseline", "--batch", "64"],
    ] {
        let mut v = train(extra);
        let scoring = v["scoring"].take();
        assert_eq!(
            scoring["used_ahead"], 41,
            "{extra:?}: every evaluation came from a batch: {scoring}"
        );
        assert_eq!(
            v, one,
            "{extra:?}: the batched run is the one-at-a-time run"
        );
    }
    for (flag, value) in [("--batch", "0"), ("--batch", "many"), ("--isa", "sse9")] {
        let out = run(
            COORDCTL,
            &[
                "train",
                "--l1",
                "0,0",
                "--l2",
                "0,0",
                "--method",
                "random_search",
                "--seed",
                "1",
                flag,
                value,
            ],
        );
        assert!(!out.status.success(), "{flag} {value} accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(flag) && !err.contains("panicked"),
            "{flag} {value}: {err}"
        );
    }
}

#[test]
fn train_and_coopt_give_the_same_run_on_the_kernel_and_the_reference_engine() {
    let train = |engine: &str| {
        let args = [
            "train",
            "--l1",
            "0.5,0.5",
            "--l2",
            "0.5,-0.5",
            "--method",
            "separable_nes",
            "--seed",
            "2",
            "--max-steps",
            "20",
            "--steps",
            "3000",
            "--json",
            "--engine",
            engine,
        ];
        json(&run(COORDCTL, &args))
    };
    let (mut fast, mut reference) = (train("fast"), train("reference"));
    assert_eq!(
        (fast["engine"].as_str(), reference["engine"].as_str()),
        (Some("fast"), Some("reference"))
    );
    for key in ["engine", "scoring"] {
        fast[key] = serde_json::Value::Null;
        reference[key] = serde_json::Value::Null;
    }
    assert_eq!(
        fast, reference,
        "training: the kernel gives the scalar reference's bits"
    );
    let coopt = |engine: &str| {
        let args = [
            "coopt",
            "--variant",
            "baseline",
            "--seed",
            "3",
            "--max-evals",
            "40",
            "--steps",
            "3000",
            "--dtw-stride",
            "25",
            "--json",
            "--engine",
            engine,
        ];
        let mut v = json(&run(COORDCTL, &args));
        v["engine"] = serde_json::Value::Null;
        v["scoring"] = serde_json::Value::Null;
        v
    };
    assert_eq!(
        coopt("fast"),
        coopt("reference"),
        "co-optimization: the same"
    );
    let bad = run(
        COORDCTL,
        &[
            "train",
            "--l1",
            "0,0",
            "--l2",
            "0,0",
            "--method",
            "random_search",
            "--seed",
            "1",
            "--engine",
            "gpu",
        ],
    );
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--engine"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
