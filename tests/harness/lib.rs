//! The harness of goodbody's integration tests: real coordinator, worker and
//! coordctl processes on 127.0.0.1, a real SQLite file, real signals.
//!
//! Binaries are the workspace's own, built by `cargo test --workspace` next to the
//! test executables; [`bin`] refuses one older than its sources.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, Command, Output, Stdio};
use std::time::{Duration, Instant};

pub mod history;
pub mod hosts;
pub mod http;
pub mod proxy;
pub mod slurm_cluster;
pub mod webdriver;

pub use goodbody_test_support::{json, noop_campaign, noop_output, rt, Scratch};

/// The path of a workspace binary (`coordinator`, `worker`, `coordctl`), checked to be
/// newer than every source it is built from.
///
/// `cargo test -p goodbody-tests` does not rebuild other packages' binaries, so a test
/// could otherwise run yesterday's `coordctl` against today's code and pass or fail for
/// the wrong reason.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target profile directory");
    let p = dir.join(name);
    assert!(
        p.exists(),
        "{} is missing: build the workspace binaries (cargo test --workspace does)",
        p.display()
    );
    let built = std::fs::metadata(&p)
        .and_then(|m| m.modified())
        .expect("binary's modification time");
    // The crates each binary is built from (folders under the workspace root).
    let crates: &[&str] = match name {
        "worker" => &["common", "proto", "proto/process", "worker"],
        "coordinator" => &["common", "proto", "proto/process", "coordinator"],
        _ => &[
            "common",
            "proto",
            "proto/process",
            "worker",
            "coordinator",
            "coordinator/coordctl",
            "coordinator/report",
        ],
    };
    if let Some((newest, source)) = newest_source(crates) {
        assert!(
            built >= newest,
            "{} is older than {}, which it is built from: run `cargo test --workspace` (or `cargo build --workspace`) so the tests do not run a stale binary",
            p.display(),
            source.display()
        );
    }
    p
}

/// The most recently modified source of the given crates (the `.rs` files of their
/// `src/` and `build.rs`, migrations and `.proto` files: what every change to them
/// rebuilds), looked up once per test process and set of crates. Manifests are left out:
/// a change to a dev-dependency does not rebuild a binary.
fn newest_source(crates: &'static [&'static str]) -> Option<(std::time::SystemTime, PathBuf)> {
    type Newest = Option<(std::time::SystemTime, PathBuf)>;
    static CACHE: std::sync::Mutex<Vec<(&'static [&'static str], Newest)>> =
        std::sync::Mutex::new(Vec::new());
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, n)) = cache.iter().find(|(c, _)| *c == crates) {
        return n.clone();
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent()?;
    let mut newest: Newest = None;
    let mut stack: Vec<PathBuf> = crates
        .iter()
        .flat_map(|c| ["src", "migrations", "proto", "build.rs"].map(|e| root.join(c).join(e)))
        .collect();
    while let Some(path) = stack.pop() {
        let Ok(meta) = std::fs::metadata(&path) else {
            continue;
        };
        if meta.is_dir() {
            stack.extend(
                std::fs::read_dir(&path)
                    .into_iter()
                    .flatten()
                    .flatten()
                    .map(|e| e.path()),
            );
        } else if path
            .extension()
            .is_some_and(|e| e == "rs" || e == "sql" || e == "proto")
        {
            if let Ok(m) = meta.modified() {
                if newest.as_ref().is_none_or(|(t, _)| m > *t) {
                    newest = Some((m, path));
                }
            }
        }
    }
    cache.push((crates, newest.clone()));
    newest
}

/// Sends a signal to a child.
pub fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a pid we spawned; failure (already exited) is harmless.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

/// Waits for a child to exit, at most `limit`; kills it and panics past that.
pub fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("wait") {
            return s;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("process {} did not exit within {limit:?}", child.id());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Polls `f` until it returns `Some`, at most `limit`.
pub fn wait_for<T>(what: &str, limit: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            start.elapsed() < limit,
            "timed out after {limit:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A free loopback address, `127.0.0.1:PORT`, for a listener a test starts.
pub fn free_port() -> String {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .to_string()
}

/// A coordinator process.
pub struct Coordinator {
    /// The process.
    pub child: Child,
    /// Its address, e.g. `127.0.0.1:41234`.
    pub addr: String,
}

impl Coordinator {
    /// Starts a coordinator on a free loopback port over `db`, with short leases.
    pub fn start(db: &Path, extra: &[&str]) -> Self {
        Self::start_on(db, "127.0.0.1:0", extra)
    }

    /// Starts a coordinator on a given address.
    pub fn start_on(db: &Path, listen: &str, extra: &[&str]) -> Self {
        Self::spawn(db, listen, extra, None, &[])
    }

    /// Starts a coordinator whose log, with its history events (`history.rs`), goes to
    /// `log`.
    pub fn start_logged(db: &Path, extra: &[&str], log: &Path) -> Self {
        Self::spawn(db, "127.0.0.1:0", extra, Some(log), &[])
    }

    /// Starts a logged coordinator with extra environment variables.
    pub fn start_logged_env(db: &Path, extra: &[&str], log: &Path, env: &[(&str, &str)]) -> Self {
        Self::spawn(db, "127.0.0.1:0", extra, Some(log), env)
    }

    fn spawn(
        db: &Path,
        listen: &str,
        extra: &[&str],
        log: Option<&Path>,
        env: &[(&str, &str)],
    ) -> Self {
        let mut args = vec!["--db", db.to_str().unwrap(), "--listen", listen];
        if !extra.contains(&"--lease-ttl") {
            args.extend(["--lease-ttl", "2s"]);
        }
        if !extra.contains(&"--restart-grace") {
            args.extend(["--restart-grace", "3s"]);
        }
        let mut cmd = Command::new(bin("coordinator"));
        cmd.args(&args).args(extra).stdout(Stdio::piped());
        cmd.envs(env.iter().copied());
        match log {
            Some(path) => cmd
                .env("GOODBODY_LOG", "warn,goodbody::history=debug")
                .stderr(std::fs::File::create(path).expect("coordinator log")),
            None => cmd.env("GOODBODY_LOG", "warn").stderr(Stdio::inherit()),
        };
        let mut child = cmd.spawn().expect("start coordinator");
        let mut line = String::new();
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        stdout
            .read_line(&mut line)
            .expect("coordinator prints its address");
        let addr = line
            .trim()
            .strip_prefix("listening on ")
            .unwrap_or_else(|| panic!("unexpected first line: {line}"))
            .to_string();
        // Whatever it prints later (`metrics on ADDR`) must not meet a closed pipe.
        std::thread::spawn(move || std::io::copy(&mut stdout, &mut std::io::sink()));
        Self { child, addr }
    }

    /// The coordinator's URL.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// SIGKILLs it.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Coordinator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A worker command: one thread, checkpoints every second, standard output discarded.
fn worker_command(url: &str, extra: &[&str], log_filter: &str) -> Command {
    let mut c = Command::new(bin("worker"));
    c.args([
        "--coordinator",
        url,
        "--threads",
        "1",
        "--checkpoint-every",
        "1s",
    ])
    .args(extra)
    .env("GOODBODY_LOG", log_filter)
    .stdout(Stdio::null());
    c
}

/// Starts a worker process.
pub fn worker(url: &str, extra: &[&str]) -> Child {
    worker_command(url, extra, "info")
        .stderr(Stdio::piped())
        .spawn()
        .expect("start worker")
}

/// Starts a worker process whose log, with its history events, goes to `log`.
pub fn worker_logged(url: &str, extra: &[&str], log: &Path) -> Child {
    worker_command(url, extra, "info,goodbody::history=debug")
        .stderr(std::fs::File::create(log).expect("worker log"))
        .spawn()
        .expect("start worker")
}

/// Starts a worker process that follows the coordinator's URL in `file`
/// (`--coordinator-file`), its log with its history events going to `log`.
pub fn worker_following(file: &Path, extra: &[&str], log: &Path) -> Child {
    Command::new(bin("worker"))
        .args(["--coordinator-file", file.to_str().unwrap()])
        .args(["--threads", "1", "--checkpoint-every", "1s"])
        .args(extra)
        .env("GOODBODY_LOG", "info,goodbody::history=debug")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("worker log"))
        .spawn()
        .expect("start worker")
}

/// Runs coordctl to completion.
pub fn coordctl(args: &[&str]) -> Output {
    Command::new(bin("coordctl"))
        .args(args)
        .env("GOODBODY_LOG", "warn")
        .output()
        .expect("run coordctl")
}

/// A process killed (and reaped) when the test lets go of it, however the test ends.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A long-running coordctl (`run --http-listen`, `dashboard`): started with its standard
/// error piped and read until a line containing `said` (within `within`). Returns the
/// process, the lines read so far and the rest of its standard error.
pub fn coordctl_until(
    args: &[&str],
    said: &str,
    within: Duration,
) -> (Child, Vec<String>, BufReader<ChildStderr>) {
    let mut child = Command::new(bin("coordctl"))
        .args(args)
        .env("GOODBODY_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run coordctl");
    let mut err = BufReader::new(child.stderr.take().expect("piped stderr"));
    let mut lines = Vec::new();
    wait_for(
        &format!("coordctl {} to say {said:?}", args.first().unwrap_or(&"")),
        within,
        || {
            let mut line = String::new();
            err.read_line(&mut line).ok()?;
            lines.push(line.clone());
            line.contains(said).then_some(())
        },
    );
    (child, lines, err)
}

/// Runs coordctl and returns its stdout, asserting success.
pub fn coordctl_ok(args: &[&str]) -> String {
    let out = coordctl(args);
    assert!(
        out.status.success(),
        "coordctl {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `coordctl status --json` of a coordinator.
pub fn status(url: &str) -> serde_json::Value {
    serde_json::from_str(&coordctl_ok(&["status", "--coordinator", url, "--json"]))
        .expect("status JSON")
}

/// Exports every science table (no provenance) of a database as one string.
pub fn export_all(db: &Path) -> String {
    let mut all = String::new();
    for what in ["sweep", "training", "coopt", "dtw"] {
        all.push_str(&coordctl_ok(&[
            "export",
            "--db",
            db.to_str().unwrap(),
            "--what",
            what,
            "--out",
            "-",
            "--no-provenance",
        ]));
    }
    all
}

/// Runs a campaign with `coordctl run` in a scratch folder and returns its export.
pub fn reference_export(campaign: &Path, scratch: &Scratch) -> String {
    let out = scratch.path("reference");
    coordctl_ok(&[
        "run",
        campaign.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    export_all(&out.join("campaign.db"))
}

/// Seconds per optimizer step of a random search on the body that never succeeds
/// (`l1 = l2 = (0, 0)`) with `sim_steps`-step trajectories, timed on `probe` steps of it:
/// what tests whose jobs must outlast a time window size their budgets by, since a fixed
/// budget's time differs several-fold between CPUs.
pub fn seconds_per_training_step(sim_steps: u32, probe: u64) -> f64 {
    let t = Instant::now();
    coordctl_ok(&[
        "train",
        "--l1",
        "0,0",
        "--l2",
        "0,0",
        "--method",
        "random_search",
        "--seed",
        "1",
        "--steps",
        &sim_steps.to_string(),
        "--max-steps",
        &probe.to_string(),
        "--json",
    ]);
    t.elapsed().as_secs_f64() / probe as f64
}

/// One training job of about `seconds` of this machine's core, long enough to be
/// interrupted mid-run (by SIGTERM, by a worker's own time limit, by an allocation's end):
/// a random search on the body that never succeeds, with a budget sized by timing 20,000
/// steps of the same run first. A fixed budget's time differs several-fold between CPUs:
/// 120,000 steps took 12 s on a Zen 3 EPYC and 3.5 s on a Zen 5, which then finished
/// inside a 4 s time limit.
pub fn long_training(name: &str, seconds: f64) -> String {
    let per_step = seconds_per_training_step(3000, 20_000);
    let steps = ((seconds / per_step) as u64).clamp(100_000, 20_000_000);
    eprintln!(
        "{name}: a job of {steps} steps ({:.2} s of 20,000)",
        per_step * 20_000.0
    );
    format!(
        "name = \"{name}\"\nseed = 3\n[sim]\nsteps = 3000\n[training]\n\
         methods = [\"random_search\"]\nseeds = [1]\nsensor_points = 3\ndesigns = [40]\n\
         max_steps = {steps}\n"
    )
}

/// A small campaign with every phase, quick to run.
pub const SMALL_CAMPAIGN: &str = r#"
name = "small"
seed = 7

[sim]
steps = 1500

[sweep]
sensor_points = 3
weight_points = 5
designs = [0, 13, 40, 66, 78]

[training]
methods = ["random_search", "separable_nes", "de_rand_1_bin"]
seeds = 2
sensor_points = 3
designs = [13, 40, 78]
max_steps = 8

[coopt]
variants = ["coopt", "baseline"]
seeds = 1
max_evals = 60
dtw_stride = 40

[noop]
count = 6
millis = 100

[jobs]
max_attempts = 3
retry_backoff_ms = 100
"#;

/// A read-only connection to a campaign's database, for checking what a run left.
pub async fn read_only(db: &Path) -> sqlx::sqlite::SqliteConnection {
    use sqlx::Connection;
    let opts = sqlx::sqlite::SqliteConnectOptions::new()
        .filename(db)
        .read_only(true);
    sqlx::sqlite::SqliteConnection::connect_with(&opts)
        .await
        .unwrap()
}

/// What a fault cost a campaign, from its database once the coordinator is gone: leases
/// granted beyond one per job (jobs re-run or resumed), CPU-seconds lost to expired
/// leases, and the first result stored after `since_ms` (Unix ms), if any.
pub fn fault_figures(db: &Path, since_ms: i64) -> (u64, f64, Option<i64>) {
    use sqlx::Connection;
    rt().block_on(async {
        let mut c = crate::read_only(db).await;
        let leases: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM leases")
            .fetch_one(&mut c)
            .await
            .unwrap();
        let jobs: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM jobs")
            .fetch_one(&mut c)
            .await
            .unwrap();
        let wasted: f64 = sqlx::query_scalar("SELECT COALESCE(SUM(wasted_seconds), 0.0) FROM jobs")
            .fetch_one(&mut c)
            .await
            .unwrap();
        let first: Option<i64> =
            sqlx::query_scalar("SELECT MIN(created_ms) FROM results WHERE created_ms > ?")
                .bind(since_ms)
                .fetch_one(&mut c)
                .await
                .unwrap();
        c.close().await.unwrap();
        ((leases - jobs).max(0) as u64, wasted, first)
    })
}

/// Now, in Unix milliseconds (the coordinator's clock).
pub fn unix_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// A fresh virtualenv at `dir` (`python3 -m venv`): its `bin/` folder, or why there is
/// none.
pub fn venv(dir: &Path) -> Result<PathBuf, String> {
    let made = Command::new("python3")
        .args(["-m", "venv"])
        .arg(dir)
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if !made.status.success() {
        return Err(format!(
            "python3 -m venv: {}",
            String::from_utf8_lossy(&made.stderr)
        ));
    }
    Ok(dir.join("bin"))
}

/// A test that needs Python's venv or the package index, which are missing (`why`):
/// a failure under `GOODBODY_REQUIRE_PYTHON=1`, which `.ci/run` sets after installing
/// Python; else a line saying the test skipped.
pub fn python_missing(test: &str, why: &str) {
    assert!(
        std::env::var("GOODBODY_REQUIRE_PYTHON").as_deref() != Ok("1"),
        "GOODBODY_REQUIRE_PYTHON=1 but {why}"
    );
    eprintln!("{test} test skipped: {why}");
}
