//! The Python package (`python/`, issue 32) built and used as its README says: `pip
//! install ./python` into a throwaway virtualenv, `python -c "import goodbody; ..."`
//! printing the baseline's counts, the pytest suite (`python/tests`: every function
//! against the command line's output, bad input, Ctrl-C, a live coordinator process),
//! and the notebook `examples/reproduce.ipynb` executed by nbclient.
//!
//! The wheel is built by maturin into this workspace's own target folder with the dev
//! profile (`MATURIN_PEP517_ARGS`; the release profile for `cargo test --release`),
//! which compiles in a few minutes where a release build of the workspace takes ten;
//! the pytest suite compares it with this build's `coordctl`, `coordinator` and
//! `worker`.
//!
//! Skipped with a message where Python's venv or the package index is unavailable,
//! unless `GOODBODY_REQUIRE_PYTHON=1` (which `.ci/run` sets, after installing Python).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use goodbody_tests::*;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// Runs a command, returning its output or why it failed.
fn run(cmd: &mut Command) -> Result<String, String> {
    let out = cmd
        .output()
        .map_err(|e| format!("{:?}: {e}", cmd.get_program()))?;
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    if out.status.success() {
        Ok(text)
    } else {
        Err(format!("{cmd:?} failed ({}):\n{text}", out.status))
    }
}

#[test]
fn the_package_installs_equals_the_cli_and_runs_its_notebook() {
    let s = Scratch::new("python");
    let venv = match venv(&s.path("venv")) {
        Ok(v) => v,
        Err(why) => return python_missing("python", &why),
    };
    // The binaries pytest compares the package with, checked to be this build's.
    let bin_dir = bin("coordctl").parent().unwrap().to_path_buf();
    bin("coordinator");
    bin("worker");
    // maturin cannot build with the test profile (cargo would compile the extension as
    // a test harness), so a debug test build gets the dev profile's wheel (the science
    // crate at opt-level 3 there too) and a release one the release profile's.
    let profile = match bin_dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => "dev",
        Some(other) => other,
        None => panic!("no profile folder in {}", bin_dir.display()),
    };
    let python = root().join("python");
    let started = Instant::now();
    let installed = run(Command::new(venv.join("pip"))
        .args(["install", "-q"])
        .arg(format!("{}[test,notebook]", python.display()))
        .env("CARGO_TARGET_DIR", root().join("target"))
        .env("MATURIN_PEP517_ARGS", format!("--profile {profile}")));
    if let Err(why) = &installed {
        return python_missing("python", why);
    }
    eprintln!(
        "pip install ./python[test,notebook]: {:.0} s (profile {profile})",
        started.elapsed().as_secs_f64()
    );

    // The README's check, in a folder away from the sources (the installed package,
    // not python/goodbody, must answer).
    let printed = run(Command::new(venv.join("python"))
        .current_dir(s.path(""))
        .args([
            "-c",
            "import goodbody; print(goodbody.design((0.5, 0.5), (0.5, -0.5))['g'])",
        ]))
    .unwrap();
    assert_eq!(printed.trim(), "[12811, 146, 336, 1322, 26]");

    let started = Instant::now();
    // From the scratch folder, not python/: there `import goodbody` would find the
    // sources (and any extension a `maturin develop` left beside them) before the wheel.
    let pytest = run(Command::new(venv.join("python"))
        .current_dir(s.path(""))
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(python.join("tests"))
        .env("GOODBODY_BIN_DIR", &bin_dir)
        .env("GOODBODY_EXPECT_WHEEL", "1")
        .env("TMPDIR", s.path("")));
    let text = pytest.unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "pytest: {:.0} s: {}",
        started.elapsed().as_secs_f64(),
        text.lines().last().unwrap_or("")
    );
    assert!(text.contains(" passed"), "{text}");
    assert!(!text.contains("skipped"), "no Python test may skip: {text}");

    let started = Instant::now();
    let out = s.path("notebook");
    let executed = run(Command::new(venv.join("python"))
        .arg(python.join("tests/run_notebook.py"))
        .arg(root().join("examples/reproduce.ipynb"))
        .arg(s.path("reproduce.executed.ipynb"))
        .env("GOODBODY_NOTEBOOK_OUT", &out)
        .env("MPLBACKEND", "Agg"))
    .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "notebook: {:.0} s: {}",
        started.elapsed().as_secs_f64(),
        executed.trim()
    );
    for figure in [
        "notebook_ml_vs_mci.png",
        "notebook_training_de_rand_2_bin.png",
        "notebook_trajectories.png",
    ] {
        let len = std::fs::metadata(out.join(figure))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(len > 1000, "the notebook drew no {figure}");
    }
    assert!(
        out.join("report.md").exists(),
        "the notebook's run wrote no report"
    );
}
