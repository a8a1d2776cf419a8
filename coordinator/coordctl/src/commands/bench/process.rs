//! The coordinator as its own process for `coordctl bench --coordinator-process`: the
//! workspace's `coordinator` binary on the bench's database, and a sampler of its memory
//! and open file descriptors from `/proc`, so that what a coordinator needs for N workers
//! is measured apart from the simulated workers (which, in one process with it, would
//! double the descriptors and hide its memory).

use std::path::{Path, PathBuf};
use std::time::Duration;

use tokio::sync::watch;

/// The peaks a sampler saw.
#[derive(Debug, Clone, Copy, Default)]
pub struct Peaks {
    /// Largest resident set, MiB (the kernel's `VmHWM` at the end, if larger).
    pub rss_mb: f64,
    /// Most open file descriptors at once.
    pub fds: usize,
}

/// Resident set now and at its highest (`VmRSS`, `VmHWM`), in MiB.
fn memory(pid: u32) -> Option<(f64, f64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
            .map(|kb| kb / 1024.0)
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

fn fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| d.count())
        .unwrap_or(0)
}

/// Samples `pid` every 100 ms until `stop`, then once more.
pub async fn sample(pid: u32, mut stop: watch::Receiver<bool>) -> Peaks {
    let mut peaks = Peaks::default();
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    loop {
        if let Some((rss, hwm)) = memory(pid) {
            peaks.rss_mb = peaks.rss_mb.max(rss).max(hwm);
        }
        peaks.fds = peaks.fds.max(fds(pid));
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return peaks,
        }
    }
}

/// A running `coordinator` process; stopped by SIGTERM when dropped.
pub struct CoordinatorProcess {
    child: tokio::process::Child,
    /// Its gRPC address, `http://HOST:PORT`.
    pub url: String,
    /// Its dashboard's address, when asked for.
    pub dashboard: Option<std::net::SocketAddr>,
}

impl CoordinatorProcess {
    /// Starts the `coordinator` binary beside this one on `db`, with `--http-listen` on a
    /// free loopback port when `dashboard`.
    pub async fn start(db: &Path, dashboard: bool) -> anyhow::Result<CoordinatorProcess> {
        let exe = std::env::current_exe()?;
        let bin: PathBuf = exe.with_file_name("coordinator");
        anyhow::ensure!(
            bin.exists(),
            "--coordinator-process: {} is missing (build the workspace's binaries)",
            bin.display()
        );
        let addr_file = db.with_extension("addr");
        let web = if dashboard {
            Some(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?)
        } else {
            None
        };
        let mut cmd = tokio::process::Command::new(&bin);
        cmd.arg("--db")
            .arg(db)
            .args(["--listen", "127.0.0.1:0", "--no-slurm-poll"])
            .arg("--addr-file")
            .arg(&addr_file);
        if let Some(w) = web {
            cmd.args(["--http-listen", &w.to_string()]);
        }
        cmd.env("GOODBODY_LOG", "warn")
            .stdout(std::process::Stdio::null())
            .kill_on_drop(true);
        let child = cmd
            .spawn()
            .map_err(|e| anyhow::anyhow!("{}: {e}", bin.display()))?;
        let mut waited = 0;
        let addr = loop {
            if let Ok(text) = std::fs::read_to_string(&addr_file) {
                if text.ends_with('\n') {
                    let _ = std::fs::remove_file(&addr_file);
                    break text.trim().to_string();
                }
            }
            anyhow::ensure!(waited < 600, "the coordinator did not start within 60 s");
            waited += 1;
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        if let Some(w) = web {
            while tokio::net::TcpStream::connect(w).await.is_err() {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
        Ok(CoordinatorProcess {
            child,
            url: format!("http://{addr}"),
            dashboard: web,
        })
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.child.id().unwrap_or(0)
    }

    /// Stops it with SIGTERM (its clean shutdown) and waits for it.
    pub async fn stop(mut self) -> anyhow::Result<()> {
        let pid = self.pid();
        std::process::Command::new("kill")
            .args(["-TERM", &pid.to_string()])
            .status()?;
        let status = tokio::time::timeout(Duration::from_secs(60), self.child.wait()).await??;
        anyhow::ensure!(status.success(), "the coordinator ended with {status}");
        Ok(())
    }
}
