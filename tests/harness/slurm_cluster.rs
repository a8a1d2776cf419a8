//! The real single-node SLURM cluster the SLURM tests run on (`../shared/tools/
//! slurm-local/`), shared by `slurm.rs` and `alloc.rs` (separate test binaries, which
//! cargo runs one after the other, so they never share the cluster at once).
//!
//! It needs root and Debian's SLURM packages, which the scripts install and start. A test
//! runs whenever those scripts are there and it runs as root (so `.ci/run`'s plain `cargo
//! test --workspace` runs it); `GOODBODY_SLURM_TEST=0` skips it, `GOODBODY_SLURM_TEST=1`
//! makes a missing prerequisite a failure.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The folder of the cluster's scripts (`GOODBODY_SLURM_TOOLS`, else the shared one).
pub fn tools() -> PathBuf {
    std::env::var_os("GOODBODY_SLURM_TOOLS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/tools/slurm-local")
        })
}

/// Runs a command that must succeed; its standard output.
pub fn sh(cmd: &str, args: &[&str]) -> String {
    let out = Command::new(cmd)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{cmd}: {e}"));
    assert!(
        out.status.success(),
        "{cmd} {args:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Whether this SLURM test should run here (and why not, printed, when it should not).
pub fn wanted(test: &str) -> bool {
    let wanted = std::env::var("GOODBODY_SLURM_TEST").ok();
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let have_tools = tools().join("slurm-up.sh").exists();
    match wanted.as_deref() {
        Some("0") => {
            eprintln!("{test} skipped: GOODBODY_SLURM_TEST=0");
            false
        }
        Some("1") => {
            assert!(
                root && have_tools,
                "GOODBODY_SLURM_TEST=1 needs root and {}",
                tools().display()
            );
            true
        }
        _ if !(root && have_tools) => {
            eprintln!(
                "{test} skipped: needs root and {} (set GOODBODY_SLURM_TEST=1 to insist)",
                tools().display()
            );
            false
        }
        _ => true,
    }
}

/// The cluster, up; torn down when dropped, also when the test fails. Every test brings
/// it up with the same settings: 4 CPUs advertised, `KillWait` 10 s, credentials that
/// expire after 5 s (a requeued job starts again quickly), and `--mem` enforced by the
/// memory cgroup.
pub struct Cluster;

impl Cluster {
    /// Brings it up.
    pub fn up() -> Self {
        let script = tools().join("slurm-up.sh");
        assert!(
            script.exists(),
            "{} is missing (set GOODBODY_SLURM_TOOLS)",
            script.display()
        );
        let out = Command::new("bash")
            .arg(&script)
            .env("SLURM_LOCAL_CPUS", "4")
            .env("SLURM_LOCAL_KILLWAIT", "10")
            .env("SLURM_LOCAL_CRED_EXPIRE", "5")
            .env("SLURM_LOCAL_TASK", "cgroup")
            .env("SLURM_LOCAL_CONSTRAIN_RAM", "yes")
            .output()
            .expect("run slurm-up.sh");
        assert!(
            out.status.success(),
            "slurm-up.sh failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        Cluster
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(tools().join("slurm-down.sh"))
            .output();
    }
}

/// The coordinator batch script of `deploy/slurm/`.
pub fn coordinator_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/slurm/coordinator.sbatch")
}

/// The worker batch script of `deploy/slurm/`.
pub fn workers_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/slurm/workers.sbatch")
}

/// The Prometheus text of a coordinator's metrics endpoint, scraped with the campaign's
/// `token` when it has one (the endpoint then needs it); anything but a 200 fails the
/// test, so a refused scrape never reads as counters of zero.
pub fn metrics(addr: &str, token: Option<&str>) -> String {
    use std::io::{Read, Write};
    let mut sock = std::net::TcpStream::connect(addr).unwrap();
    let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    sock.write_all(
        format!("GET /metrics HTTP/1.1\r\nHost: x\r\n{auth}Connection: close\r\n\r\n").as_bytes(),
    )
    .unwrap();
    let mut body = String::new();
    sock.read_to_string(&mut body).unwrap();
    assert!(
        body.starts_with("HTTP/1.1 200"),
        "metrics scrape refused: {body}"
    );
    body
}

/// One counter of that text (`name{labels}`).
pub fn counter(metrics: &str, series: &str) -> u64 {
    let prefix = format!("{series} ");
    metrics
        .lines()
        .find_map(|l| l.strip_prefix(prefix.as_str()))
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(0)
}
