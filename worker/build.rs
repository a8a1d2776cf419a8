//! Records what this build was made from, for the provenance of every result and report
//! (`build_info`): the git commit and whether the tree had changes, the SHA-256 of
//! `Cargo.lock`, and the compiler's version. Outside a git checkout (a source archive)
//! the commit is "unknown". The script reruns when the commit, the index, the lock file
//! or any source folder changes, so "dirty" follows edits.

use std::path::Path;
use std::process::Command;

fn output(cmd: &mut Command) -> Option<String> {
    let out = cmd.output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for watched in [
        ".git/HEAD",
        ".git/index",
        "Cargo.lock",
        "common/src",
        "proto/src",
        "proto/proto",
        "worker/src",
        "coordinator/src",
        "coordinator/migrations",
        "coordinator/coordctl/src",
    ] {
        println!("cargo:rerun-if-changed={}", root.join(watched).display());
    }
    // No optional locks: `git status` would otherwise refresh the index, which this
    // script watches.
    let git = |args: &[&str]| {
        output(
            Command::new("git")
                .env("GIT_OPTIONAL_LOCKS", "0")
                .arg("-C")
                .arg(&root)
                .args(args),
        )
    };
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    // Changes to tracked files only: the build's own output and scratch files are not
    // part of what was built.
    let dirty = match git(&["status", "--porcelain", "--untracked-files=no"]) {
        Some(s) => !s.is_empty(),
        None => false,
    };
    let lock = output(Command::new("sha256sum").arg(root.join("Cargo.lock")))
        .and_then(|s| s.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "unknown".into());
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc = output(Command::new(rustc).arg("--version")).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=GOODBODY_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=GOODBODY_GIT_DIRTY={dirty}");
    println!("cargo:rustc-env=GOODBODY_CARGO_LOCK_SHA256={lock}");
    println!("cargo:rustc-env=GOODBODY_RUSTC_VERSION={rustc}");
}
