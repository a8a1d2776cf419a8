//! The project's citation metadata and every committed results folder's RO-Crate,
//! validated by the tools their communities use, in a throwaway virtualenv (never a
//! runtime dependency): `cffconvert --validate` for CITATION.cff; ro-crate-py and
//! rocrate-validator's workflow-run-crate-0.5 profile for each
//! `results/*/ro-crate-metadata.json` (`tests/scripts/check_ro_crate.py`).
//!
//! Skipped with a message where Python's venv or the package index is unavailable,
//! unless `GOODBODY_REQUIRE_PYTHON=1` (which `.ci/run` sets, after installing Python).

use std::path::{Path, PathBuf};
use std::process::Command;

use goodbody_tests::*;

/// A virtualenv with the validators, or why there is none.
fn venv(s: &Scratch) -> Result<PathBuf, String> {
    let bin = goodbody_tests::venv(&s.path("venv"))?;
    let pip = Command::new(bin.join("pip"))
        .args(["install", "-q", "rocrate", "roc-validator", "cffconvert"])
        .output()
        .map_err(|e| format!("pip: {e}"))?;
    if !pip.status.success() {
        return Err(format!(
            "pip install: {}",
            String::from_utf8_lossy(&pip.stderr)
        ));
    }
    Ok(bin.join("python"))
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn citation_cff_and_every_results_crate_validate() {
    let s = Scratch::new("metadata");
    let python = match venv(&s) {
        Ok(p) => p,
        Err(why) => return python_missing("metadata", &why),
    };
    let cff = Command::new(python.with_file_name("cffconvert"))
        .args(["--validate", "-i"])
        .arg(root().join("CITATION.cff"))
        .output()
        .unwrap();
    assert!(
        cff.status.success(),
        "CITATION.cff: {}{}",
        String::from_utf8_lossy(&cff.stdout),
        String::from_utf8_lossy(&cff.stderr)
    );
    // Every results folder with a report is a crate.
    let mut folders: Vec<PathBuf> = std::fs::read_dir(root().join("results"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("report.json").exists())
        .collect();
    folders.sort();
    assert!(folders.len() >= 5, "{folders:?}");
    for f in &folders {
        assert!(
            f.join("ro-crate-metadata.json").exists(),
            "{} has no RO-Crate",
            f.display()
        );
    }
    let out = Command::new(&python)
        .arg(root().join("tests/scripts/check_ro_crate.py"))
        .args(&folders)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    for f in &folders {
        assert!(
            text.contains(&format!(
                "{}: workflow-run-crate-0.5 REQUIRED ok",
                f.display()
            )),
            "{text}"
        );
    }
}
