//! `coordctl verify` on a results folder laid out by `deploy/results/publish.sh` from a
//! real campaign run: it passes on the folder as written, recomputing every job bit for
//! bit, and fails naming the culprit on tampered copies — a changed g4, a changed figure,
//! a removed row, a report number edited by hand — whether or not the forger also
//! rewrote the MANIFEST.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use goodbody_report::tables::{parquet::to_parquet, read::from_parquet};
use goodbody_tests::*;
use serde_json::Value;

/// The quick campaign run once and published, shared by every test of this file.
fn published() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let s = Scratch::new("verify-published");
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let db = s.path("quick.db");
        coordctl_ok(&[
            "run",
            root.join("campaigns/quick.toml").to_str().unwrap(),
            "--db",
            db.to_str().unwrap(),
            "--out",
            s.path("run-report").to_str().unwrap(),
            "--quiet",
        ]);
        let out = s.path("quick");
        let status = Command::new("bash")
            .arg(root.join("deploy/results/publish.sh"))
            .arg(&out)
            .arg(root.join("campaigns/quick.toml"))
            .arg(&db)
            .env("COORDCTL", bin("coordctl"))
            .env("GOODBODY_LOG", "warn")
            .output()
            .expect("run publish.sh");
        assert!(
            status.status.success(),
            "publish.sh: {}",
            String::from_utf8_lossy(&status.stderr)
        );
        // The scratch folder outlives the tests that share it.
        std::mem::forget(s);
        out
    })
}

/// A copy of the published folder to tamper with.
fn copy(name: &str) -> (Scratch, PathBuf) {
    let s = Scratch::new(name);
    let dst = s.path("folder");
    let status = Command::new("cp")
        .arg("-r")
        .arg(published())
        .arg(&dst)
        .status()
        .unwrap();
    assert!(status.success());
    (s, dst)
}

/// `coordctl verify` of `dir` with `args`: success, and standard output and error.
fn verify(dir: &Path, args: &[&str]) -> (bool, String, String) {
    let mut all = vec!["verify", dir.to_str().unwrap(), "--seed", "7"];
    all.extend_from_slice(args);
    let out = coordctl(&all);
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Asserts that verify fails and its error names every one of `culprits`.
fn fails_naming(dir: &Path, args: &[&str], culprits: &[&str]) {
    let (ok, stdout, stderr) = verify(dir, args);
    assert!(!ok, "verify passed a tampered folder:\n{stdout}");
    for c in culprits {
        assert!(
            stderr.contains(c),
            "the error does not name {c:?}:\n{stderr}\n{stdout}"
        );
    }
}

/// Rewrites a Parquet table in place with `change` applied to its rows.
fn tamper_table(path: &Path, change: impl FnOnce(&[String], &mut Vec<Vec<Value>>)) {
    let mut t = from_parquet(path).unwrap();
    change(&t.header, &mut t.rows);
    std::fs::write(path, to_parquet(&t).unwrap()).unwrap();
}

fn column(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

fn remanifest(dir: &Path) {
    coordctl_ok(&["manifest", dir.to_str().unwrap()]);
}

#[test]
fn a_published_folder_verifies_with_every_job_recomputed_bit_for_bit() {
    let dir = published();
    let (ok, stdout, stderr) = verify(dir, &["--all", "--json"]);
    assert!(ok, "{stderr}\n{stdout}");
    let v: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["seed"], 7);
    let verdicts = v["verdicts"].as_array().unwrap();
    let names: Vec<&str> = verdicts
        .iter()
        .map(|c| c["check"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["manifest", "report", "tables", "recomputed"]);
    assert!(verdicts.iter().all(|c| c["pass"] == true), "{stdout}");
    // Every job of the campaign, every phase and method, was run again.
    let recomputed = verdicts[3]["detail"].as_str().unwrap();
    assert!(recomputed.starts_with("681 of 681 jobs"), "{recomputed}");
    for group in [
        "sweep",
        "random_search",
        "generating_set_search",
        "separable_nes",
        "de_rand_2_bin",
        "coopt coopt",
        "coopt baseline",
    ] {
        assert!(recomputed.contains(group), "{group}: {recomputed}");
    }
    // The folder holds the archive, the readable tables, the campaign and the report;
    // `sha256sum -c` checks the manifest without goodbody.
    for f in [
        "data/quick-results.parquet",
        "data/quick-sweep.parquet",
        "data/quick-training.parquet",
        "data/quick-coopt.parquet",
        "data/quick-dtw.parquet",
        "campaigns/quick.toml",
        "report.json",
        "MANIFEST",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let sums = Command::new("sha256sum")
        .args(["-c", "--quiet", "MANIFEST"])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        sums.status.success(),
        "{}",
        String::from_utf8_lossy(&sums.stdout)
    );
    // The report says where its numbers came from.
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let src = &report["provenance"]["sources"][0];
    assert_eq!(src["source"], "quick-results.parquet");
    assert_eq!(src["jobs"], 681);
    assert_eq!(src["isa"][0]["jobs"], 681);
    assert!(src["builds"][0]["name"]
        .as_str()
        .unwrap()
        .starts_with("goodbody "));
    assert_eq!(
        report["provenance"]["written"]["build"]["commit"]
            .as_str()
            .unwrap()
            .len(),
        40
    );
}

#[test]
fn a_changed_g4_is_named_by_the_manifest_and_by_the_tables_when_the_manifest_is_rewritten() {
    let (_s, dir) = copy("verify-g4");
    let table = dir.join("data/quick-sweep.parquet");
    let mut design = Value::Null;
    tamper_table(&table, |h, rows| {
        let (g4, d) = (column(h, "g4"), column(h, "design"));
        design = rows[10][d].clone();
        rows[10][g4] = Value::from(rows[10][g4].as_u64().unwrap() + 1);
    });
    fails_naming(
        &dir,
        &["--sample", "0"],
        &["data/quick-sweep.parquet", "the file was changed"],
    );
    remanifest(&dir);
    fails_naming(
        &dir,
        &["--sample", "0"],
        &["quick-sweep.parquet: row 11", &format!("design={design}")],
    );
}

#[test]
fn a_result_forged_consistently_everywhere_is_caught_by_its_recomputation() {
    let (_s, dir) = copy("verify-forged");
    // One training run's best weight changed in the archive and in the readable table
    // alike, and the manifest rewritten: only running the job again can tell.
    let mut key = String::new();
    tamper_table(&dir.join("data/quick-results.parquet"), |h, rows| {
        let (phase, payload, k) = (
            column(h, "phase"),
            column(h, "payload"),
            column(h, "job_key"),
        );
        let row = rows.iter_mut().find(|r| r[phase] == "training").unwrap();
        let mut out: Value = serde_json::from_str(row[payload].as_str().unwrap()).unwrap();
        let w = &mut out["result"]["best_weights"][0];
        *w = Value::from(w.as_f64().unwrap() + 0.25);
        row[payload] = Value::from(out.to_string());
        key = row[k].as_str().unwrap().to_string();
    });
    tamper_table(&dir.join("data/quick-training.parquet"), |h, rows| {
        let (w1, k) = (column(h, "w1"), column(h, "job_key"));
        let row = rows.iter_mut().find(|r| r[k] == key.as_str()).unwrap();
        row[w1] = Value::from(row[w1].as_f64().unwrap() + 0.25);
    });
    remanifest(&dir);
    fails_naming(
        &dir,
        &["--all"],
        &[&format!("job {key}"), "best_weights[0]", "(recomputed)"],
    );
}

#[test]
fn a_changed_figure_is_named() {
    let (_s, dir) = copy("verify-figure");
    let figure = std::fs::read_dir(dir.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "png"))
        .unwrap();
    let name = figure.file_name().unwrap().to_str().unwrap().to_string();
    let mut bytes = std::fs::read(&figure).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    std::fs::write(&figure, bytes).unwrap();
    fails_naming(
        &dir,
        &["--sample", "0"],
        &[&format!("figures/{name}"), "the file was changed"],
    );
    remanifest(&dir);
    fails_naming(
        &dir,
        &["--sample", "0"],
        &[&format!("figures/{name}: differs")],
    );
}

#[test]
fn a_removed_row_is_named_in_a_readable_table_and_in_the_archive() {
    let (_s, dir) = copy("verify-row");
    let mut n = 0;
    tamper_table(&dir.join("data/quick-training.parquet"), |_, rows| {
        n = rows.len();
        rows.remove(3);
    });
    remanifest(&dir);
    let named = format!(
        "quick-training.parquet: {} rows, its results give {n}",
        n - 1
    );
    fails_naming(&dir, &["--sample", "0"], &[&named]);
    let (_s2, dir) = copy("verify-archive-row");
    tamper_table(&dir.join("data/quick-results.parquet"), |_, rows| {
        rows.remove(0);
    });
    remanifest(&dir);
    // The report of one result fewer is not the committed report.
    fails_naming(
        &dir,
        &["--sample", "0"],
        &["report.json", "committed", "rebuilt", "(report)"],
    );
}

#[test]
fn a_report_number_edited_by_hand_is_named_by_its_path() {
    let (_s, dir) = copy("verify-report");
    let path = dir.join("report.json");
    let mut report: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let m = &mut report["sweep"]["best_ml"]["m_l"];
    let was = m.as_f64().unwrap();
    *m = Value::from(was * 1.01);
    std::fs::write(&path, serde_json::to_string_pretty(&report).unwrap()).unwrap();
    remanifest(&dir);
    fails_naming(
        &dir,
        &["--sample", "0"],
        &["report.json.sweep.best_ml.m_l", &format!("rebuilt {was}")],
    );
}

#[test]
fn a_folder_without_a_manifest_or_sources_is_refused_by_name() {
    let (_s, dir) = copy("verify-bare");
    std::fs::remove_file(dir.join("MANIFEST")).unwrap();
    fails_naming(&dir, &["--sample", "0"], &["has no MANIFEST"]);
    let (_s2, dir) = copy("verify-nosource");
    std::fs::remove_file(dir.join("data/quick-results.parquet")).unwrap();
    remanifest(&dir);
    fails_naming(
        &dir,
        &["--sample", "0"],
        &["names the source quick-results.parquet, which is not in the folder"],
    );
}
