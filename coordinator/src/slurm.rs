//! Asking SLURM why workers went silent: one rate-limited poller for the whole campaign.
//!
//! A lease that expires with no word from its worker ends `lost`. When the worker ran
//! under SLURM, SLURM may know more: the memory cgroup killed it (`OUT_OF_MEMORY`), its
//! time limit ran out (`TIMEOUT`), its node failed (`NODE_FAIL`), it was preempted. The
//! poller collects every lost attempt not yet checked, asks SLURM about all their jobs in
//! **one** call, and refines each attempt's reason ([`Reason::from_slurm_state`]), so
//! that the retry caps of `[jobs]` apply to what really happened.
//!
//! Calls: at most one SLURM command per `interval` (default 30 s: at most 2 calls a
//! minute, whatever the size of the campaign), and none at all while no lost attempt
//! waits. `sacct` is asked where the cluster has accounting; on the first failure (no
//! slurmdbd) the poller uses `scontrol show job` for the rest of its life, which lists
//! every job SLURM still remembers (`MinJobAge`, 300 s by default) in one call. A
//! command that fails, or runs past [`CALL_TIMEOUT`], means "try later": nothing is
//! marked, and the next tick asks again. An attempt whose job SLURM does not name, or
//! names with a state that says nothing (`FAILED`, `COMPLETED`), stays `lost` and is
//! not asked about again.

use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use goodbody_common::attempt::Reason;
use tokio::sync::watch;

use crate::lease::Clock;
use crate::metrics::Metrics;
use crate::store::Store;

/// The longest a single SLURM command may take before it is abandoned.
pub const CALL_TIMEOUT: Duration = Duration::from_secs(20);

/// Lost attempts asked about per call.
const BATCH: u32 = 500;

/// Which command answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Backend {
    Sacct,
    Scontrol,
}

/// The states `sacct -n -P -X --format=JobIDRaw,State` prints, by job id.
pub fn parse_sacct(out: &str) -> HashMap<String, String> {
    out.lines()
        .filter_map(|l| {
            let (id, state) = l.trim().split_once('|')?;
            Some((id.trim().to_string(), state.trim().to_string()))
        })
        .filter(|(id, _)| !id.is_empty())
        .collect()
}

/// The states `scontrol show job -o` prints (one job per line, `JobId=N ... JobState=S`),
/// by job id.
pub fn parse_scontrol(out: &str) -> HashMap<String, String> {
    out.lines()
        .filter_map(|l| {
            let mut id = None;
            let mut state = None;
            for field in l.split_whitespace() {
                if let Some(v) = field.strip_prefix("JobId=") {
                    id = Some(v.to_string());
                } else if let Some(v) = field.strip_prefix("JobState=") {
                    state = Some(v.to_string());
                }
            }
            Some((id?, state?))
        })
        .collect()
}

/// Runs one SLURM command (no shell, no input) and returns its standard output, or why
/// it failed: it could not start, exited non-zero (with its standard error), or ran past
/// [`CALL_TIMEOUT`] and was killed. Every caller treats a failure as "try later".
pub async fn call(program: &str, args: &[&str]) -> Result<String, String> {
    let child = tokio::process::Command::new(program)
        .args(args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .map_err(|e| format!("{program}: {e}"))?;
    match tokio::time::timeout(CALL_TIMEOUT, child.wait_with_output()).await {
        Ok(Ok(out)) if out.status.success() => {
            Ok(String::from_utf8_lossy(&out.stdout).into_owned())
        }
        Ok(Ok(out)) => {
            let stderr = String::from_utf8_lossy(&out.stderr).trim().to_string();
            tracing::debug!(program, %stderr, "SLURM command failed");
            Err(format!("{program} exited with {}: {stderr}", out.status))
        }
        Ok(Err(e)) => Err(format!("{program}: {e}")),
        Err(_) => Err(format!(
            "{program} ran past {} s and was killed",
            CALL_TIMEOUT.as_secs()
        )),
    }
}

/// Asks SLURM about the lost attempts every `interval` until told to stop.
pub async fn poll(
    store: Store,
    clock: Arc<dyn Clock>,
    interval: Duration,
    metrics: Arc<Metrics>,
    mut stop: watch::Receiver<bool>,
) {
    let calls = &metrics.slurm_calls;
    let mut backend = Backend::Sacct;
    let mut tick = tokio::time::interval(interval);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        let lost = match store.lost_slurm_attempts(BATCH).await {
            Ok(l) if l.is_empty() => continue,
            Ok(l) => l,
            Err(e) => {
                tracing::warn!(error = %e, "SLURM poller: cannot read lost attempts");
                continue;
            }
        };
        let mut ids: Vec<&str> = lost.iter().map(|(_, job)| job.as_str()).collect();
        ids.sort_unstable();
        ids.dedup();
        let states = match backend {
            Backend::Sacct => {
                calls.sacct.fetch_add(1, Ordering::Relaxed);
                let list = ids.join(",");
                match call(
                    "sacct",
                    &["-n", "-P", "-X", "--format=JobIDRaw,State", "-j", &list],
                )
                .await
                {
                    Ok(out) => parse_sacct(&out),
                    Err(_) => {
                        tracing::info!("SLURM poller: sacct unavailable (no accounting?); asking scontrol from now on");
                        backend = Backend::Scontrol;
                        continue;
                    }
                }
            }
            Backend::Scontrol => {
                calls.scontrol.fetch_add(1, Ordering::Relaxed);
                match call("scontrol", &["show", "job", "-o"]).await {
                    Ok(out) => parse_scontrol(&out),
                    Err(e) => {
                        tracing::warn!(error = %e, "SLURM poller: scontrol failed; trying again later");
                        continue;
                    }
                }
            }
        };
        let now = clock.now_ms();
        let mut checked = Vec::new();
        for (lease, job) in &lost {
            match states.get(job) {
                // Still running (a hung worker) or waiting: ask again later.
                Some(s)
                    if s.starts_with("RUNNING")
                        || s.starts_with("PENDING")
                        || s.starts_with("COMPLETING") => {}
                Some(s) => {
                    if let Some(reason) = Reason::from_slurm_state(s) {
                        if let Err(e) = store.refine_lost(*lease, reason, now).await {
                            tracing::warn!(error = %e, %lease, "SLURM poller: cannot refine");
                            continue;
                        }
                        tracing::info!(%lease, slurm_job = %job, state = %s, %reason, "lost attempt refined from SLURM");
                    }
                    checked.push(*lease);
                }
                // SLURM no longer remembers it (or never ran it): nothing more to learn.
                None => checked.push(*lease),
            }
        }
        if let Err(e) = store.mark_slurm_checked(&checked).await {
            tracing::warn!(error = %e, "SLURM poller: cannot record its checks");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sacct_and_scontrol_output_give_each_jobs_state() {
        let sacct = "1203|OUT_OF_MEMORY\n1204|CANCELLED by 0\n1205|COMPLETED\n\n";
        let s = parse_sacct(sacct);
        assert_eq!(s.get("1203").map(String::as_str), Some("OUT_OF_MEMORY"));
        assert_eq!(
            s.get("1204").and_then(|v| Reason::from_slurm_state(v)),
            Some(Reason::Preempted)
        );
        assert_eq!(s.len(), 3);
        let scontrol = "JobId=17 ArrayJobId=16 ArrayTaskId=1 JobName=w UserId=root(0) JobState=OUT_OF_MEMORY Reason=OutOfMemory ExitCode=0:125\n\
                        JobId=18 JobName=w JobState=TIMEOUT Reason=TimeLimit\n\
                        garbage line without fields\n";
        let s = parse_scontrol(scontrol);
        assert_eq!(
            s.get("17").and_then(|v| Reason::from_slurm_state(v)),
            Some(Reason::Oom)
        );
        assert_eq!(
            s.get("18").and_then(|v| Reason::from_slurm_state(v)),
            Some(Reason::Timeout)
        );
        assert_eq!(s.len(), 2);
    }
}
