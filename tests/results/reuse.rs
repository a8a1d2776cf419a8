//! Exact reuse between real campaign runs: a campaign that shares the quick campaign's
//! sweep (the same designs, grid and settings) but not its seed takes every sweep result
//! from the quick campaign's database by content key and computes the rest; its results
//! are then recomputed from scratch and compared bit for bit; the report says what was
//! reused and from where; `coordctl why` names the field that keeps a job from being
//! reused; bad `--reuse` arguments are refused by name.

use std::path::Path;

use goodbody_tests::*;
use serde_json::Value;

fn quick_with(name: &str, seed: u64) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("campaigns/quick.toml")).unwrap();
    text.replace(
        "name = \"quick\"\nseed = 1",
        &format!("name = \"{name}\"\nseed = {seed}"),
    )
}

fn run(campaign: &Path, db: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "run",
        campaign.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let o = coordctl(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Every result's output and side-car by job key (what reuse must reproduce exactly).
fn outputs(db: &Path) -> Vec<(String, String, String)> {
    let text = coordctl_ok(&[
        "export",
        "--db",
        db.to_str().unwrap(),
        "--what",
        "results",
        "--format",
        "json",
        "--out",
        "-",
    ]);
    let rows: Vec<Value> = serde_json::from_str(&text).unwrap();
    let mut v: Vec<(String, String, String)> = rows
        .iter()
        .map(|r| {
            (
                r["job_key"].as_str().unwrap().to_string(),
                r["payload"].as_str().unwrap().to_string(),
                r["blob"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_campaign_sharing_the_sweep_reuses_it_exactly_and_says_so() {
    let s = Scratch::new("reuse");
    let first = s.write("quick.toml", &quick_with("quick", 1));
    let a = s.path("a.db");
    run(&first, &a, &s.path("a"), &[]);
    // Another seed: the sweeps (which draw no random numbers) are the same jobs, the
    // training and co-optimization runs are not.
    let second = s.write("other.toml", &quick_with("other", 2));
    let b = s.path("b.db");
    let o = coordctl(&[
        "run",
        second.to_str().unwrap(),
        "--db",
        b.to_str().unwrap(),
        "--out",
        s.path("b").to_str().unwrap(),
        "--reuse",
        a.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout).into_owned();
    let status: Value = serde_json::from_str(&coordctl_ok(&[
        "status",
        "--db",
        a.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    let sweeps = status["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["group"] == "sweep")
        .unwrap()["done"]
        .as_u64()
        .unwrap();
    assert!(said.contains(&format!("reused {sweeps} results")), "{said}");
    // The report says how many and from where.
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(s.path("b/report.json")).unwrap()).unwrap();
    let reused = &report["provenance"]["sources"][0]["reused"][0];
    assert_eq!(reused["jobs"], sweeps);
    assert_eq!(reused["origin"], a.to_str().unwrap());
    assert!(reused["cpu_seconds"].as_f64().unwrap() > 0.0);
    assert!(std::fs::read_to_string(s.path("b/report.md"))
        .unwrap()
        .contains("were reused from"));
    // Reused results are the bits a recomputation gives: the same campaign from scratch.
    let c = s.path("c.db");
    run(&second, &c, &s.path("c"), &[]);
    let (reuse_run, fresh) = (outputs(&b), outputs(&c));
    assert_eq!(reuse_run.len(), fresh.len());
    assert!(
        reuse_run == fresh,
        "a reused result differs from its recomputation"
    );
    // And the two reports agree on every number of the science.
    let fresh_report: Value =
        serde_json::from_str(&std::fs::read_to_string(s.path("c/report.json")).unwrap()).unwrap();
    for section in ["sweep", "training", "coopt", "reproduction"] {
        assert_eq!(report[section], fresh_report[section], "{section}");
    }
    // `why` names the field that keeps a training run from being reused, and a match.
    let train_key = fresh
        .iter()
        .map(|(k, _, _)| k)
        .find(|k| k.contains(":training/"))
        .unwrap();
    let why: Value = serde_json::from_str(&coordctl_ok(&[
        "why",
        train_key,
        "--db",
        b.to_str().unwrap(),
        "--against",
        a.to_str().unwrap(),
        "--json",
    ]))
    .unwrap();
    assert_eq!(why["matches"], Value::Null, "{why}");
    assert_eq!(why["differs"]["field"], "seed", "{why}");
    assert_eq!(
        (
            why["differs"]["here"].as_u64(),
            why["differs"]["there"].as_u64()
        ),
        (Some(2), Some(1))
    );
    let sweep_key = fresh
        .iter()
        .map(|(k, _, _)| k)
        .find(|k| k.contains(":sweep/"))
        .unwrap();
    let why = coordctl_ok(&[
        "why",
        sweep_key,
        "--db",
        b.to_str().unwrap(),
        "--against",
        a.to_str().unwrap(),
    ]);
    assert!(why.contains("matches quick:sweep/"), "{why}");
}

#[test]
fn a_campaign_file_names_its_reuse_and_bad_reuse_is_refused_by_name() {
    let s = Scratch::new("reuse-file");
    let first = s.write("quick.toml", &quick_with("quick", 1));
    let a = s.path("a.db");
    run(&first, &a, &s.path("a"), &[]);
    // The same campaign under another name: every job is the same, so every result is
    // taken and nothing computed.
    let listed = s.write(
        "again.toml",
        &format!(
            "{}\n[reuse]\ndatabases = [\"a.db\"]\n",
            quick_with("again", 1)
        ),
    );
    let b = s.path("b.db");
    let said = run(&listed, &b, &s.path("b"), &[]);
    assert!(said.contains("reused 681 results"), "{said}");
    assert_eq!(
        outputs(&a)
            .iter()
            .map(|(_, p, b)| (p, b))
            .collect::<Vec<_>>(),
        outputs(&b)
            .iter()
            .map(|(_, p, b)| (p, b))
            .collect::<Vec<_>>()
    );
    // Refusals.
    let missing = coordctl(&[
        "run",
        first.to_str().unwrap(),
        "--db",
        s.path("x.db").to_str().unwrap(),
        "--out",
        s.path("x").to_str().unwrap(),
        "--reuse",
        s.path("nope.db").to_str().unwrap(),
    ]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.db: no such database"));
    let own = coordctl(&[
        "run",
        first.to_str().unwrap(),
        "--db",
        a.to_str().unwrap(),
        "--out",
        s.path("a").to_str().unwrap(),
        "--reuse",
        a.to_str().unwrap(),
    ]);
    assert!(
        String::from_utf8_lossy(&own.stderr).contains("this campaign's own database"),
        "{}",
        String::from_utf8_lossy(&own.stderr)
    );
    let remote = coordctl(&[
        "submit",
        first.to_str().unwrap(),
        "--coordinator",
        "http://127.0.0.1:9",
        "--reuse",
        a.to_str().unwrap(),
    ]);
    assert!(!remote.status.success());
    assert!(String::from_utf8_lossy(&remote.stderr)
        .contains("--reuse (or [reuse] databases) needs --db"));
}
