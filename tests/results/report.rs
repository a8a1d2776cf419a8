//! The report of a tiny campaign agrees with statistics recomputed from its exported CSVs.

use std::collections::BTreeMap;

use goodbody_common::stats;
use goodbody_tests::*;

/// The cells of one CSV line: a quoted cell (the job key's commas) is one cell, `""`
/// inside it a quote.
fn cells(line: &str) -> Vec<String> {
    let (mut out, mut cell, mut quoted) = (Vec::new(), String::new(), false);
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cell.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cell)),
            c => cell.push(c),
        }
    }
    out.push(cell);
    out
}

fn csv(text: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<String> = cells(lines.next().unwrap());
    lines
        .map(|l| header.iter().cloned().zip(cells(l)).collect())
        .collect()
}

fn f(row: &BTreeMap<String, String>, k: &str) -> f64 {
    row[k]
        .parse()
        .unwrap_or_else(|_| panic!("{k} = {:?}", row[k]))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1e-12)
}

/// `coordctl export --format parquet` of a table (provenance included) against its CSV:
/// the same columns, rows and cells — whole numbers as INT64, floats as DOUBLE equal to
/// the CSV's text parsed, booleans, strings, empty cells null.
fn parquet_reads_back_as_csv(db: &std::path::Path, what: &str, s: &Scratch) {
    use parquet::basic::Type as Physical;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::Field;
    let file = s.path(&format!("{what}.parquet"));
    let (db, out) = (db.to_str().unwrap(), file.to_str().unwrap());
    coordctl_ok(&[
        "export", "--db", db, "--what", what, "--format", "parquet", "--out", out,
    ]);
    let text = coordctl_ok(&["export", "--db", db, "--what", what, "--out", "-"]);
    let mut lines = text.lines();
    let header: Vec<String> = cells(lines.next().unwrap());
    let rows: Vec<Vec<String>> = lines.map(cells).collect();
    let reader = SerializedFileReader::new(std::fs::File::open(&file).unwrap()).unwrap();
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    let names: Vec<String> = (0..schema.num_columns())
        .map(|i| schema.column(i).name().to_string())
        .collect();
    assert_eq!(names, header, "{what}: the CSV's columns, in order");
    let physical = |name: &str| {
        schema
            .column(names.iter().position(|n| *n == name).unwrap())
            .physical_type()
    };
    for (name, want) in [
        ("seed", Physical::INT64),
        ("design", Physical::INT64),
        ("m_l", Physical::DOUBLE),
        ("censored", Physical::BOOLEAN),
        ("host", Physical::BYTE_ARRAY),
    ] {
        if names.iter().any(|n| n == name) {
            assert_eq!(physical(name), want, "{what}.{name}");
        }
    }
    let mut n = 0;
    for (row, want) in reader.get_row_iter(None).unwrap().zip(&rows) {
        let row = row.unwrap();
        for ((name, field), cell) in row.get_column_iter().zip(want) {
            let same = match field {
                Field::Null => cell.is_empty(),
                Field::Long(v) => cell.parse::<i64>() == Ok(*v),
                Field::Double(v) => cell.parse::<f64>().map(|c| c.to_bits()) == Ok(v.to_bits()),
                Field::Bool(v) => cell.parse::<bool>() == Ok(*v),
                Field::Str(v) => v == cell,
                other => panic!("{what}.{name}: unexpected {other:?}"),
            };
            assert!(
                same,
                "{what} row {n}, {name}: parquet {field:?}, CSV {cell:?}"
            );
        }
        n += 1;
    }
    assert_eq!(n, rows.len(), "{what}: every row");
    assert!(n > 0, "{what}: a table to compare");
}

/// Full-length trajectories on designs that include the best of the 3-point grid, so
/// every statistic has variation to work with.
const REPORT_CAMPAIGN: &str = r#"
name = "report"
seed = 11
[sweep]
sensor_points = 3
weight_points = 9
designs = [8, 13, 40, 66, 78]
[training]
methods = ["random_search", "generating_set_search", "de_rand_1_bin"]
seeds = 2
designs = [8, 13, 40, 66, 78]
max_steps = 8
[coopt]
variants = ["coopt", "baseline"]
seeds = 2
max_evals = 80
dtw_stride = 50
"#;

#[test]
fn report_numbers_match_a_recomputation_from_the_export() {
    let s = Scratch::new("report");
    let campaign = s.write("report.toml", REPORT_CAMPAIGN);
    let out = s.path("run");
    let text = coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    assert!(
        text.contains("report: "),
        "coordctl run ends by printing the report path: {text}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let db = out.join("campaign.db");
    let export = |what: &str| {
        csv(&coordctl_ok(&[
            "export",
            "--db",
            db.to_str().unwrap(),
            "--what",
            what,
            "--out",
            "-",
        ]))
    };

    // Sweep: M_L against M_CI.
    let sweep = export("sweep");
    let ml: Vec<f64> = sweep.iter().map(|r| f(r, "m_l")).collect();
    let mci: Vec<f64> = sweep.iter().map(|r| f(r, "m_ci")).collect();
    let c = stats::pearson(&ml, &mci).unwrap();
    assert!(close(
        report["sweep"]["corr_ml_mci"]["r"].as_f64().unwrap(),
        c.r
    ));
    assert!(close(
        report["sweep"]["corr_ml_mci"]["p"].as_f64().unwrap(),
        c.p
    ));
    let metrics: BTreeMap<String, (f64, f64)> = sweep
        .iter()
        .map(|r| {
            (
                format!("{},{},{},{}", r["l1x"], r["l1y"], r["l2x"], r["l2y"]),
                (f(r, "m_l"), f(r, "m_ci")),
            )
        })
        .collect();

    // Training: per method, metric against the per-design mean evaluations to success.
    let training = export("training");
    let sweep_by_design: BTreeMap<String, String> = sweep
        .iter()
        .map(|r| {
            (
                r["design"].clone(),
                format!("{},{},{},{}", r["l1x"], r["l1y"], r["l2x"], r["l2y"]),
            )
        })
        .collect();
    let mut methods: Vec<String> = training.iter().map(|r| r["method"].clone()).collect();
    methods.sort();
    methods.dedup();
    assert_eq!(methods.len(), 3);
    for m in &methods {
        let mut per: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for r in training.iter().filter(|r| &r["method"] == m) {
            let e = if r["evals_to_success"].is_empty() {
                f(r, "evaluations")
            } else {
                f(r, "evals_to_success")
            };
            per.entry(r["design"].clone()).or_default().push(e);
        }
        let (mut x1, mut x2, mut y) = (vec![], vec![], vec![]);
        for (d, v) in &per {
            let (a, b) = metrics[&sweep_by_design[d]];
            x1.push(a);
            x2.push(b);
            y.push(v.iter().sum::<f64>() / v.len() as f64);
        }
        for (key, x) in [("ml", &x1), ("mci", &x2)] {
            let want = &report["training"][m][key];
            match stats::pearson(x, &y) {
                Some(c) => {
                    assert!(close(want["r"].as_f64().unwrap(), c.r), "{m} {key}");
                    assert!(close(want["p"].as_f64().unwrap(), c.p), "{m} {key}");
                }
                None => assert!(want.is_null(), "{m} {key}: {want}"),
            }
        }
    }

    // Co-optimization: Mann-Whitney U of evaluations to success (censored at evaluations).
    let coopt = export("coopt");
    let sample = |v: &str| -> Vec<f64> {
        coopt
            .iter()
            .filter(|r| r["variant"] == v)
            .map(|r| {
                if r["evals_to_success"].is_empty() {
                    f(r, "evaluations")
                } else {
                    f(r, "evals_to_success")
                }
            })
            .collect()
    };
    let mw = stats::mann_whitney(&sample("coopt"), &sample("baseline")).unwrap();
    assert_eq!(report["coopt"]["mannwhitney"]["u"].as_f64().unwrap(), mw.u);
    assert!(close(
        report["coopt"]["mannwhitney"]["p"].as_f64().unwrap(),
        mw.p
    ));
    assert_eq!(
        report["coopt"]["mannwhitney"]["method"],
        serde_json::to_value(mw.method).unwrap()
    );

    // Every figure of model.md §7 is there, as PNG and SVG, and linked from report.md.
    for name in [
        "design_baseline",
        "design_best_ml",
        "design_best_mci",
        "ml_vs_mci",
        "coopt_solved",
        "coopt_dtw",
    ]
    .into_iter()
    .map(String::from)
    .chain(methods.iter().map(|m| format!("training_{m}")))
    {
        for ext in ["png", "svg"] {
            let p = out.join("figures").join(format!("{name}.{ext}"));
            assert!(
                std::fs::metadata(&p)
                    .map(|m| m.len() > 1000)
                    .unwrap_or(false),
                "{} missing or empty",
                p.display()
            );
        }
        assert!(
            md.contains(&format!("figures/{name}.png")),
            "report.md links {name}"
        );
    }
    assert!(md.contains("The campaign is complete."));

    // Each table as Parquet reads back as its CSV, cell for cell, in typed columns.
    for what in ["sweep", "training", "coopt", "dtw"] {
        parquet_reads_back_as_csv(&db, what, &s);
    }
}

#[test]
fn a_partial_campaign_reports_what_is_missing() {
    let s = Scratch::new("partial");
    let campaign = s.write("c.toml", "name = \"p\"\n[sim]\nsteps = 500\n[sweep]\nsensor_points = 3\nweight_points = 3\ndesigns = [0, 78]\n[noop]\ncount = 2\nmillis = 10\n");
    let db = s.path("c.db");
    coordctl_ok(&[
        "submit",
        campaign.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    let out = s.path("rep");
    coordctl_ok(&[
        "report",
        "--db",
        db.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("sweep: 2 of 2 jobs not finished"), "{md}");
    assert!(md.contains("No sweep results yet."));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert!(json["sweep"].is_null());
    assert!(!json["completeness"]["missing"]
        .as_array()
        .unwrap()
        .is_empty());
}

/// A campaign split into two design ranges, each its own campaign and database, and
/// reported with `--merge`, gives the report of the whole run at once.
#[test]
fn a_campaign_run_as_parts_and_merged_reports_like_the_whole() {
    let s = Scratch::new("report-merge");
    let part = |name: &str, designs: &str| {
        format!("name = \"{name}\"\nseed = 3\n[sim]\nsteps = 2000\n[sweep]\nsensor_points = 3\nweight_points = 7\ndesigns = {designs}\n")
    };
    let mut dbs = Vec::new();
    for (name, designs) in [
        ("whole", "{ start = 0, end = 81 }"),
        ("part-a", "{ start = 0, end = 40 }"),
        ("part-b", "{ start = 40, end = 81 }"),
    ] {
        let c = s.write(&format!("{name}.toml"), &part(name, designs));
        let out = s.path(name);
        coordctl_ok(&[
            "run",
            c.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--workers",
            "2",
            "--quiet",
        ]);
        dbs.push(out.join("campaign.db").to_str().unwrap().to_string());
    }
    let merged = s.path("merged");
    coordctl_ok(&[
        "report",
        "--db",
        &dbs[1],
        "--merge",
        &dbs[2],
        "--out",
        merged.to_str().unwrap(),
    ]);
    let read = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
    };
    let (whole, parts) = (read(&s.path("whole")), read(&merged));
    assert_eq!(whole["sweep"]["designs"], 81);
    assert_eq!(
        parts["sweep"]["designs"], 81,
        "every design once, none twice"
    );
    for key in ["best_ml", "best_mci", "corr_ml_mci", "baseline"] {
        assert_eq!(whole["sweep"][key], parts["sweep"][key], "{key}");
    }
    // Merging a database with itself adds nothing.
    let twice = s.path("twice");
    coordctl_ok(&[
        "report",
        "--db",
        &dbs[0],
        "--merge",
        &dbs[0],
        "--out",
        twice.to_str().unwrap(),
    ]);
    assert_eq!(read(&twice)["sweep"], whole["sweep"]);
    // A missing database is refused by name.
    let out = coordctl(&[
        "report",
        "--db",
        &dbs[0],
        "--merge",
        "/nonexistent/x.db",
        "--out",
        twice.to_str().unwrap(),
    ]);
    assert!(
        !out.status.success()
            && String::from_utf8_lossy(&out.stderr).contains("--merge /nonexistent/x.db")
    );
}

/// A part's training results read back from their Parquet table (`report --merge
/// FILE.parquet`, the form a part is committed in) report as they do from its database:
/// the table's rows come first, so the training sections are computed from them alone.
#[test]
fn a_training_table_in_parquet_reports_like_the_database_it_came_from() {
    let s = Scratch::new("report-parquet");
    let campaign = s.write(
        "report.toml",
        &REPORT_CAMPAIGN
            .replace("max_steps = 8", "max_evals = 40")
            .replace("\"de_rand_1_bin\"]", "\"de_rand_2_bin\"]"),
    );
    let out = s.path("run");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    let db = out.join("campaign.db");
    let table = s.path("training.parquet");
    coordctl_ok(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "training",
        "--format",
        "parquet",
        "--out",
        table.to_str().unwrap(),
    ]);
    let merged = s.path("merged");
    coordctl_ok(&[
        "report",
        "--db",
        db.to_str().unwrap(),
        "--merge",
        table.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    let read = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
    };
    let (want, got) = (read(&out), read(&merged));
    assert!(want["training"].as_object().is_some_and(|m| m.len() == 3));
    assert_eq!(got["training"], want["training"]);
    let claims = |v: &serde_json::Value| v["reproduction"]["claims"].clone();
    assert_eq!(claims(&got), claims(&want));
    // A table holds finished runs only, so the merged report does not call the campaign
    // complete on its counts alone; the database's own report does.
    let md = |dir: &std::path::Path| std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md(&out).contains("The campaign is complete."));
    assert!(!md(&merged).contains("The campaign is complete."));
    assert!(
        md(&merged).contains("hold finished runs only"),
        "{}",
        md(&merged)
    );
    assert_eq!(
        got["completeness"]["caveats"].as_array().map(Vec::len),
        Some(1)
    );
    // A table that is not a training table is refused by name.
    let sweep = s.path("sweep.parquet");
    coordctl_ok(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "sweep",
        "--format",
        "parquet",
        "--out",
        sweep.to_str().unwrap(),
    ]);
    let bad = coordctl(&[
        "report",
        "--db",
        db.to_str().unwrap(),
        "--merge",
        sweep.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("sweep.parquet"),
        "{err}"
    );
}

/// The reproduction table of a reduced campaign judges nothing it has not run at the
/// paper's settings.
#[test]
fn a_reduced_campaign_s_reproduction_table_claims_nothing_it_did_not_run() {
    let s = Scratch::new("report-reproduction");
    let campaign = s.write("report.toml", REPORT_CAMPAIGN);
    let out = s.path("run");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let claims = report["reproduction"]["claims"].as_array().unwrap();
    assert!(
        claims.len() >= 17,
        "every claim of the paper has a row: {}",
        claims.len()
    );
    for c in claims {
        let v = c["verdict"].as_str().unwrap();
        // A 3-point grid, 8-step budgets and 80-evaluation runs are not the paper's settings:
        // no row may say reproduced. Its two baseline runs may contradict "never solves".
        assert!(
            v == "not_run"
                || v == "underpowered"
                || (v == "differs" && c["id"] == "coopt.baseline_never_solves"),
            "{c}"
        );
        for k in ["claim", "paper", "ours", "campaign", "sample"] {
            assert!(!c[k].as_str().unwrap().is_empty(), "{k} of {c}");
        }
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("## Reproduction of the paper's claims")
            && md.contains("Verdicts follow these rules")
    );
}

#[test]
fn bench_pushes_a_real_campaign_through_a_coordinator_process_with_made_up_results_the_export_reads(
) {
    let s = Scratch::new("bench-campaign");
    let db = s.path("quick.db");
    let quick = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../campaigns/quick.toml");
    let out = coordctl(&[
        "bench",
        "--campaign",
        quick.to_str().unwrap(),
        "--keep-db",
        db.to_str().unwrap(),
        "--workers",
        "6",
        "--coordinator-process",
        "--heartbeats",
        "--follow-wait",
        "500",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&out);
    // A long-polling follower beside it read every result once.
    assert_eq!(v["follow_wait_ms"], 500);
    assert_eq!(v["follow_rows"], v["jobs"]);
    let st: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(
        v["jobs"], st["jobs"]["done"],
        "every job of the campaign completed: {v}"
    );
    assert_eq!(st["jobs"]["pending"], 0);
    assert_eq!(v["campaign"], "quick");
    assert_eq!(v["measured"], "coordinator");
    assert!(
        v["peak_fds"].as_u64().unwrap() >= 6,
        "a connection per worker at least: {v}"
    );
    assert!(v["peak_rss_mb"].as_f64().unwrap() > 1.0, "{v}");
    assert!(
        !s.path("quick.addr").exists(),
        "no address file left beside the database"
    );
    // The made-up results have the shapes the export and the report read.
    for (what, phase) in [
        ("training", "training"),
        ("sweep", "sweep"),
        ("coopt", "coopt"),
    ] {
        let text = coordctl_ok(&[
            "export",
            "--db",
            db.to_str().unwrap(),
            "--what",
            what,
            "--out",
            "-",
        ]);
        let rows = csv(&text);
        let jobs = st["groups"]
            .as_array()
            .unwrap()
            .iter()
            .find(|g| g["group"] == phase)
            .unwrap()["done"]
            .as_u64()
            .unwrap();
        // A sweep job delivers its symmetric designs as rows of their own.
        assert!(
            rows.len() as u64 >= jobs && !rows.is_empty(),
            "{what}: {} rows for {jobs} jobs",
            rows.len()
        );
    }
    // The database was closed with its log folded in.
    let wal = s.path("quick.db-wal");
    assert!(
        !wal.exists() || std::fs::metadata(&wal).unwrap().len() == 0,
        "the write-ahead log is left empty at close"
    );
    // A kept database is never overwritten.
    let again = coordctl(&[
        "bench",
        "--campaign",
        quick.to_str().unwrap(),
        "--keep-db",
        db.to_str().unwrap(),
    ]);
    assert!(
        !again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--keep-db")
    );
    // Two ways to follow at once, or a wait no coordinator makes, are refused by name.
    for (flags, says) in [
        (
            &["--follow-poll", "4", "--follow-wait", "100"][..],
            "give one",
        ),
        (&["--follow-wait", "10001"][..], "--follow-wait"),
    ] {
        let out = coordctl(&[&["bench", "--jobs", "10"][..], flags].concat());
        assert!(!out.status.success());
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(says),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// A campaign of another body and world, every phase: three sensors wired fully, three
/// environments on a ring.
const GENERAL_CAMPAIGN: &str = r#"
name = "general"
seed = 3
[sim]
steps = 1500
[world]
ring = { count = 3, radius = 3.0, first_angle = 0.5 }
[body]
sensors = 3
wiring = "full"
[sweep]
sensor_points = 2
weight_points = 5
policies = 300
designs = { start = 0, end = 16 }
[training]
methods = ["random_search", "de_rand_1_bin"]
seeds = 2
designs = [1, 6, 11]
max_evals = 150
[coopt]
variants = ["coopt", "baseline"]
seeds = 3
max_evals = 60
dtw_stride = 20
baseline = [[0.5, 0.5], [0.5, 0.0], [0.5, -0.5]]
"#;

#[test]
fn a_campaign_of_other_bodies_and_worlds_runs_every_phase_and_its_report_matches_the_export() {
    let s = Scratch::new("general");
    let campaign = s.write("general.toml", GENERAL_CAMPAIGN);
    let out = s.path("run");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let db = out.join("campaign.db");
    // The general model's jobs count under their method and variant (issue 31, point 3).
    let by: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        db.to_str().unwrap(),
        "--by",
        "method",
        "--json",
    ]))
    .unwrap();
    let groups: std::collections::BTreeMap<String, u64> = by["groups"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| {
            (
                g["group"].as_str().unwrap().to_string(),
                g["done"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(groups.get("random_search"), Some(&6), "{by}");
    assert_eq!(groups.get("de_rand_1_bin"), Some(&6), "{by}");
    assert_eq!(groups.get("coopt"), Some(&3), "{by}");
    assert_eq!(groups.get("baseline"), Some(&3), "{by}");
    let export = |what: &str| {
        csv(&coordctl_ok(&[
            "export",
            "--db",
            db.to_str().unwrap(),
            "--what",
            what,
            "--out",
            "-",
        ]))
    };

    // The sweep: 16 designs of 3 sensors, g over 0..3, metrics and their correlation.
    let sweep = export("general-sweep");
    assert_eq!(sweep.len(), 16);
    let g = &report["general"][0];
    assert_eq!(
        (
            g["sensors"].as_u64(),
            g["environments"].as_u64(),
            g["designs"].as_u64()
        ),
        (Some(3), Some(3), Some(16))
    );
    for r in &sweep {
        let counts: Vec<u64> = r["g"].split(' ').map(|c| c.parse().unwrap()).collect();
        assert_eq!(counts.len(), 4);
        assert_eq!(counts.iter().sum::<u64>(), 300);
        assert!(close(f(r, "m_l"), counts[3] as f64 / 300.0) || counts[3] == 0);
        assert_eq!(r["sensors"].split(';').count(), 3);
    }
    let ml: Vec<f64> = sweep.iter().map(|r| f(r, "m_l")).collect();
    let mci: Vec<f64> = sweep.iter().map(|r| f(r, "m_ci")).collect();
    match stats::pearson(&ml, &mci) {
        Some(c) => assert!(close(g["corr_ml_mci"]["r"].as_f64().unwrap(), c.r)),
        None => assert!(g["corr_ml_mci"].is_null()),
    }
    let best = ml.iter().copied().fold(0.0, f64::max);
    assert!(close(g["best_ml"]["m_l"].as_f64().unwrap(), best) || best == 0.0);

    // Training: six weights per run, its runs counted per method.
    let training = export("general-training");
    assert_eq!(training.len(), 3 * 2 * 2);
    assert!(training
        .iter()
        .all(|r| r["best_weights"].split(' ').count() == 6 && r["environments"] == "3"));
    let t = &report["general_training"][0]["methods"];
    assert_eq!(
        (
            t["random_search"]["runs"].as_u64(),
            t["de_rand_1_bin"]["runs"].as_u64()
        ),
        (Some(6), Some(6))
    );
    assert_eq!(
        t["random_search"]["designs"].as_u64(),
        Some(3),
        "joined to the same model's sweep"
    );

    // Co-optimization: the Mann-Whitney test recomputed from the export.
    let coopt = export("general-coopt");
    assert_eq!(coopt.len(), 6);
    let sample = |v: &str| -> Vec<f64> {
        coopt
            .iter()
            .filter(|r| r["variant"] == v)
            .map(|r| {
                if r["evals_to_success"].is_empty() {
                    f(r, "evaluations")
                } else {
                    f(r, "evals_to_success")
                }
            })
            .collect()
    };
    assert!(coopt
        .iter()
        .all(|r| r["best_genome"].split(' ').count()
            == if r["variant"] == "baseline" { 6 } else { 12 }));
    let c = &report["general_coopt"][0]["report"];
    match stats::mann_whitney(&sample("coopt"), &sample("baseline")) {
        Some(mw) => assert_eq!(c["mannwhitney"]["u"].as_f64().unwrap(), mw.u),
        None => assert!(c["mannwhitney"].is_null()),
    }
    assert_eq!(c["variants"]["coopt"]["runs"].as_u64(), Some(3));
    // The paper's tables hold none of it; every section and figure is in the report.
    assert_eq!(export("sweep").len(), 0);
    for section in [
        "Sweep of other bodies and worlds 1",
        "Training of other bodies and worlds 1",
        "Co-optimization of other bodies and worlds 1",
        "solved all 3",
    ] {
        assert!(md.contains(section), "{section}");
    }
    for name in [
        "general_1",
        "general_training_1_random_search",
        "general_coopt_1_solved",
        "general_coopt_1_dtw",
    ] {
        assert!(
            std::fs::metadata(out.join("figures").join(format!("{name}.png")))
                .map(|m| m.len() > 1000)
                .unwrap_or(false),
            "{name}"
        );
        assert!(md.contains(&format!("figures/{name}.png")), "{name}");
    }
    for what in ["general-sweep", "general-training", "general-coopt"] {
        parquet_reads_back_as_csv(&db, what, &s);
    }
}

#[test]
fn a_sweep_under_two_settings_reports_them_side_by_side() {
    let s = Scratch::new("ablation");
    let campaign = s.write(
        "ablation.toml",
        "name = \"ablation\"\n[sweep]\nsensor_points = 3\nweight_points = 7\ndesigns = [5, 75, 32, 48]\nsettings = [{ steps = 2000 }, { dt = 0.1, steps = 1000 }]\n",
    );
    let out = s.path("run");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let a = &report["ablation"];
    let settings = a["settings"].as_array().unwrap();
    assert_eq!(settings.len(), 2);
    assert_eq!(
        (settings[0]["dt"].as_f64(), settings[0]["steps"].as_u64()),
        (Some(0.05), Some(2000))
    );
    assert_eq!(
        (settings[1]["dt"].as_f64(), settings[1]["steps"].as_u64()),
        (Some(0.1), Some(1000))
    );
    assert!(settings.iter().all(|st| st["designs"].as_u64() == Some(4)
        && st["verdict"]
            .as_str()
            .unwrap()
            .starts_with("not the paper's grids")));
    assert_eq!(a["rows"].as_array().unwrap().len(), 4);
    // The other sections use the first setting's sweep, and the export holds both.
    assert_eq!(report["sweep"]["designs"].as_u64(), Some(4));
    let db = out.join("campaign.db");
    let rows = csv(&coordctl_ok(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "sweep",
        "--out",
        "-",
    ]));
    assert_eq!(rows.len(), 8);
    let mut settings: Vec<(String, String)> = rows
        .iter()
        .map(|r| (r["dt"].clone(), r["steps"].clone()))
        .collect();
    settings.sort();
    settings.dedup();
    assert_eq!(
        settings,
        vec![
            ("0.05".to_string(), "2000".to_string()),
            ("0.1".to_string(), "1000".to_string())
        ]
    );
    assert!(
        md.contains("Simulation settings side by side") && md.contains("figures/ablation_1.png")
    );
}

/// `coordctl compare-reference` on files written in the reference repository's formats
/// (none of its files are in this project): per-design metrics compared design by
/// design, training and Borg logs by their evaluations to success.
#[test]
fn compare_reference_reads_the_reference_formats_and_compares() {
    let s = Scratch::new("compare-reference");
    let campaign = s.write(
        "c.toml",
        r#"
name = "c"
seed = 1
[sweep]
sensor_points = 9
weight_points = 121
designs = [79, 6552]
[training]
methods = ["de_rand_2_bin"]
seeds = 2
designs = [79]
[coopt]
variants = ["coopt", "baseline"]
seeds = 2
dtw = false
"#,
    );
    let out = s.path("run");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    let db = out.join("campaign.db");
    let sweep = csv(&coordctl_ok(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "sweep",
        "--out",
        "-",
    ]));
    let row = |d: &str| sweep.iter().find(|r| r["design"] == d).unwrap().clone();
    let (d79, d6552) = (row("79"), row("6552"));
    let refdir = s.path("ARXIV2021");
    let write = |rel: &str, text: &str| {
        let p = refdir.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    };
    // Design 79 exactly ours; the baseline three policies more; a design we lack.
    write(
        "metrics/80.csv",
        &format!("-0.5\t-0.5\n0.5\t0.375\n{}\t{}\n", d79["m_l"], d79["m_ci"]),
    );
    let g4: f64 = d6552["g4"].parse().unwrap();
    write(
        "metrics/6553.csv",
        &format!("0.5\t0.5\n0.5\t-0.5\n{}\t0.5\n", (g4 + 3.0) / 14641.0),
    );
    write("metrics/5.csv", "-0.5\t-0.5\n-0.5\t0\n0\t0\n");
    let log = |rows: &[(u32, u32)]| {
        let mut t = "evals, mean, best, worst, success num\n".to_string();
        for (e, k) in rows {
            t.push_str(&format!("{e}, 0.5, 0.1, 1.0, {k}\n"));
        }
        t
    };
    write(
        "de_rand_2_bin/design-80_seed-1.csv",
        &log(&[(2, 0), (16, 4), (18, 4)]),
    );
    write(
        "de_rand_2_bin/design-80_seed-2.csv",
        &log(&[(2, 1), (501, 3)]),
    );
    write("borg_moea/seed-1.csv", &log(&[(51, 2), (85, 4)]));
    write("borg_moea_fixed/seed-1.csv", &log(&[(51, 0), (502, 3)]));
    let v: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "compare-reference",
        refdir.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    let m = &v["metrics"][0];
    assert_eq!(m["ours"], "campaign", "{v}");
    assert_eq!(
        (
            m["designs"].as_u64(),
            m["identical"].as_u64(),
            m["g4_identical"].as_u64(),
            m["unmatched"].as_u64()
        ),
        (Some(2), Some(1), Some(1), Some(1)),
        "{v}"
    );
    assert_eq!(m["g4_difference"][2], 3, "{v}");
    assert_eq!(m["largest"][0], 6552, "{v}");
    let t = &v["training"][0];
    assert_eq!(t["name"], "de_rand_2_bin");
    assert_eq!(
        (t["theirs"][0].as_u64(), t["theirs"][1].as_f64()),
        (Some(2), Some(258.0)),
        "{v}"
    );
    assert_eq!(
        (t["ours"][0].as_u64(), t["successes"][1].as_u64()),
        (Some(2), Some(1)),
        "{v}"
    );
    assert_eq!(t["designs"][0], 1, "{v}");
    let c: Vec<&serde_json::Value> = v["coopt"].as_array().unwrap().iter().collect();
    assert_eq!(
        (c[0]["name"].as_str(), c[0]["theirs"][1].as_f64()),
        (Some("coopt"), Some(85.0)),
        "{v}"
    );
    assert_eq!(
        (c[1]["name"].as_str(), c[1]["theirs"][1].as_f64()),
        (Some("baseline"), Some(500.0)),
        "{v}"
    );
    assert_eq!(c[0]["ours"][0], 2, "{v}");
    // Recomputed here instead of read from the campaign: the fast engine's sweep is the
    // campaign's, and the reference order's sweep of design 79 is `coordctl design`'s.
    let only = |name: &str, files: &[&str]| {
        let dir = s.path(name);
        std::fs::create_dir_all(dir.join("metrics")).unwrap();
        for f in files {
            let from = refdir.join("metrics").join(f);
            std::fs::copy(from, dir.join("metrics").join(f)).unwrap();
        }
        dir
    };
    let two = only("two", &["80.csv", "6553.csv"]);
    let recomputed = |dir: &std::path::Path, extra: &[&str]| -> serde_json::Value {
        let mut a = vec!["compare-reference", dir.to_str().unwrap(), "--json"];
        a.extend_from_slice(extra);
        serde_json::from_str(&coordctl_ok(&a)).unwrap()
    };
    let r = recomputed(&two, &["--recompute", "fast"]);
    let f = &r["metrics"][0];
    assert_eq!(f["ours"], "fast", "{r}");
    for k in [
        "designs",
        "identical",
        "g4_identical",
        "g4_difference",
        "largest",
        "g4_differing",
    ] {
        assert_eq!(f[k], m[k], "{k}: {r} against {v}");
    }
    // Every design of metrics/ is recomputed, so none is unmatched (the campaign lacked one).
    assert_eq!(f["unmatched"], 0, "{r}");
    assert!(
        r["training"].as_array().unwrap().is_empty(),
        "no campaign is read: {r}"
    );
    let one = only("one", &["80.csv"]);
    let r = recomputed(
        &one,
        &[
            "--recompute",
            "julia-order",
            "--fusion",
            "r0-b0-e1",
            "--fusion",
            "r1-b1-e1",
        ],
    );
    let rows = r["metrics"].as_array().unwrap();
    assert_eq!(
        rows.iter()
            .map(|m| m["ours"].as_str().unwrap())
            .collect::<Vec<_>>(),
        ["julia-order r0-b0-e1", "julia-order r1-b1-e1"],
        "{r}"
    );
    let design: serde_json::Value = serde_json::from_str(&coordctl_ok(&[
        "design",
        "--l1=-0.5,-0.5",
        "--l2=0.5,0.375",
        "--engine",
        "julia-order",
        "--json",
    ]))
    .unwrap();
    assert_eq!(design["engine"], "julia-order");
    assert_eq!(
        rows[0]["largest"][1], design["g"][4],
        "{r} against {design}"
    );
    // Fusion choices are the reference order's only, and are named.
    for (extra, says) in [
        (
            &["--recompute", "fast", "--fusion", "all"][..],
            "only the julia-order engines",
        ),
        (
            &["--recompute", "julia-order", "--fusion", "r2-b0-e1"][..],
            "--fusion r2-b0-e1",
        ),
    ] {
        let mut a = vec!["compare-reference", one.to_str().unwrap()];
        a.extend_from_slice(extra);
        let bad = coordctl(&a);
        let err = String::from_utf8_lossy(&bad.stderr);
        assert!(
            !bad.status.success() && err.contains(says),
            "{extra:?}: {err}"
        );
    }
    // A malformed log is refused with its file and line.
    write(
        "borg_moea/seed-2.csv",
        "evals, mean, best, worst, success num\n51, 0.5, 0.1\n",
    );
    let bad = coordctl(&[
        "compare-reference",
        refdir.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains("seed-2.csv line 2"),
        "{err}"
    );
}
