//! `coordctl design` and `coordctl simulate` as a user runs them: a real process,
//! real flags, real files.

use goodbody_test_support::{json, run};

const COORDCTL: &str = env!("CARGO_BIN_EXE_coordctl");

#[test]
fn design_json_has_the_contract_fields_and_matches_the_library() {
    let out = run(
        COORDCTL,
        &[
            "design",
            "--l1",
            "0.5,0.5",
            "--l2",
            "0.5,-0.5",
            "--weights",
            "21",
            "--json",
        ],
    );
    let v = json(&out);
    let grid = goodbody_common::sweep::Grid::new(9, 21).unwrap();
    let r = goodbody_common::sweep::sweep_design(
        &goodbody_common::sim::Design::baseline(),
        &grid,
        &goodbody_common::sim::SimParams::reference(),
    );
    let g: Vec<u64> = v["g"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(g, r.g.to_vec());
    assert_eq!(v["m_l"].as_f64().unwrap(), r.m_l);
    assert_eq!(v["m_ci"].as_f64().unwrap(), r.m_ci);
    assert_eq!(v["steps_executed"].as_u64().unwrap(), r.steps_executed);
    assert_eq!(v["design"].as_u64(), Some(6552));
}

#[test]
fn design_writes_its_overlap_matrix_as_csv() {
    let dir = std::env::temp_dir().join(format!("gb-matrix-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.csv");
    let out = run(
        COORDCTL,
        &[
            "design",
            "--l1",
            "0.5,0.5",
            "--l2",
            "0.5,-0.5",
            "--weights",
            "11",
            "--json",
            "--matrix",
            path.to_str().unwrap(),
        ],
    );
    let v = json(&out);
    let text = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 12);
    let mut g = [0u64; 5];
    for row in &rows[1..] {
        let cells: Vec<&str> = row.split(',').collect();
        assert_eq!(cells.len(), 12);
        for c in &cells[1..] {
            g[c.parse::<usize>().unwrap()] += 1;
        }
    }
    let expected: Vec<u64> = v["g"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert_eq!(g.to_vec(), expected);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn design_runs_the_instruction_set_it_is_asked_for_with_the_same_bits() {
    // `--isa` reaches the sweep (it used to be reported as the CPU's best and ignored).
    let sweep = |isa: &str| {
        json(&run(
            COORDCTL,
            &[
                "design",
                "--l1",
                "0.5,0.5",
                "--l2",
                "0.5,-0.5",
                "--weights",
                "15",
                "--isa",
                isa,
                "--json",
            ],
        ))
    };
    let base = sweep("baseline");
    assert_eq!(base["isa"], "baseline", "{base}");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        let avx2 = sweep("avx2");
        assert_eq!(avx2["isa"], "avx2", "{avx2}");
        assert_eq!(
            (&avx2["g"], &avx2["steps_executed"]),
            (&base["g"], &base["steps_executed"])
        );
    }
}

#[test]
fn design_draws_its_overlap_matrix_as_png_and_svg() {
    let dir = std::env::temp_dir().join(format!("gb-matrix-fig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for ext in ["png", "svg"] {
        let path = dir.join(format!("m.{ext}"));
        let out = run(
            COORDCTL,
            &[
                "design",
                "--l1",
                "0.5,0.5",
                "--l2",
                "0.5,-0.5",
                "--weights",
                "7",
                "--steps",
                "2000",
                "--matrix",
                path.to_str().unwrap(),
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let bytes = std::fs::read(&path).unwrap();
        if ext == "png" {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        } else {
            assert!(String::from_utf8_lossy(&bytes).contains("<svg"));
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn simulate_json_reports_scores_and_success_and_writes_a_trace() {
    let dir = std::env::temp_dir().join(format!("gb-trace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("t.csv");
    let out = run(
        COORDCTL,
        &[
            "simulate",
            "--l1",
            "0.5,0.5",
            "--l2",
            "0.5,-0.5",
            "--w1",
            "1",
            "--w2",
            "1",
            "--json",
            "--trace",
            path.to_str().unwrap(),
        ],
    );
    let v = json(&out);
    let scores = v["scores"].as_array().unwrap();
    let success = v["success"].as_array().unwrap();
    assert_eq!((scores.len(), success.len()), (4, 4));
    for (s, ok) in scores.iter().zip(success) {
        assert_eq!(s.as_f64().unwrap() < 0.075, ok.as_bool().unwrap());
    }
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("env,step,t,x,y,a,s1,s2"));
    // Environment 0's minimum distance over the trace equals its score.
    let best = lines
        .filter(|l| l.starts_with("0,"))
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (c[3] * c[3] + c[4] * c[4]).sqrt()
        })
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best, scores[0].as_f64().unwrap());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_flags_fail_with_a_message_naming_the_problem() {
    let cases: &[(&[&str], &str)] = &[
        (&["design", "--l1", "0.6,0", "--l2", "0,0"], "l1.x"),
        (&["design", "--l1", "abc,0", "--l2", "0,0"], "--l1"),
        (&["design", "--l1", "0.1", "--l2", "0,0"], "X,Y"),
        (&["design", "--l1", "0,0", "--l2", "0,0", "--dt", "0"], "dt"),
        (
            &["design", "--l1", "0,0", "--l2", "0,0", "--dt", "-0.05"],
            "dt",
        ),
        (
            &["design", "--l1", "0,0", "--l2", "0,0", "--dt", "NaN"],
            "--dt",
        ),
        (
            &["design", "--l1", "0,0", "--l2", "0,0", "--steps", "0"],
            "steps",
        ),
        (
            &["design", "--l1", "0,0", "--l2", "0,0", "--steps", "ten"],
            "--steps",
        ),
        (
            &["design", "--l1", "0,0", "--l2", "0,0", "--weights", "1"],
            "weights",
        ),
        (
            &["design", "--l1", "0,0", "--l2", "0,0", "--preset", "fast"],
            "preset",
        ),
        (
            &[
                "simulate", "--l1", "0,0", "--l2", "0,0", "--w1", "1.5", "--w2", "0",
            ],
            "w1",
        ),
        (
            &[
                "simulate", "--l1", "0,0", "--l2", "0,0", "--w1", "0", "--w2", "inf",
            ],
            "--w2",
        ),
        (
            &["simulate", "--l1", "0,0", "--l2", "0,0", "--w1", "0"],
            "--w2",
        ),
        (
            &[
                "train",
                "--l1",
                "0,0",
                "--l2",
                "0.5,0.5",
                "--method",
                "random_search",
                "--seed",
                "1",
                "--max-evals",
                "18446744073709551615",
            ],
            "--max-evals is invalid",
        ),
    ];
    for (args, needle) in cases {
        let out = run(COORDCTL, args);
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(needle),
            "{args:?}: stderr should name {needle}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        assert!(
            out.stdout.is_empty(),
            "{args:?} printed a result despite the error"
        );
    }
}

#[test]
fn verify_kernel_finds_the_fast_engine_identical_to_the_reference() {
    let v = json(&run(
        COORDCTL,
        &[
            "verify-kernel",
            "--designs",
            "4",
            "--weights",
            "13",
            "--seed",
            "3",
            "--json",
        ],
    ));
    assert_eq!(v["against"], "reference");
    assert_eq!(v["passed"], true);
    assert_eq!(v["baseline_exact"], true);
    assert_eq!(
        v["min_agreement"].as_f64(),
        Some(1.0),
        "same sine/cosine: every policy agrees"
    );
    let designs = v["designs"].as_array().unwrap();
    assert_eq!(designs.len(), 4);
    for d in designs {
        assert_eq!(d["g_fast"], d["g_reference"], "{d}");
        assert_eq!(d["differing"], 0);
    }
    // The libm comparison runs and reports its own table; only the engine name is checked.
    let v = json(&run(
        COORDCTL,
        &[
            "verify-kernel",
            "--designs",
            "1",
            "--weights",
            "5",
            "--against",
            "reference-libm",
            "--json",
        ],
    ));
    assert_eq!(v["against"], "reference-libm");
    assert_eq!(v["kernel"], "fast");
    // The reference code's order of operations: the kernel and the scalar loop agree exactly.
    let v = json(&run(
        COORDCTL,
        &[
            "verify-kernel",
            "--designs",
            "2",
            "--weights",
            "9",
            "--seed",
            "5",
            "--against",
            "reference-julia-order",
            "--json",
        ],
    ));
    assert_eq!(
        (v["kernel"].as_str(), v["against"].as_str()),
        (Some("julia-order"), Some("reference-julia-order"))
    );
    assert_eq!(v["min_agreement"].as_f64(), Some(1.0), "{v}");
    for d in v["designs"].as_array().unwrap() {
        assert_eq!(d["g_fast"], d["g_reference"], "{d}");
    }
    let out = run(
        COORDCTL,
        &["verify-kernel", "--designs", "1", "--against", "fast"],
    );
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--against"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
