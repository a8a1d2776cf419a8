//! Prometheus metrics of the coordinator: RPC counts and latency histograms, leases
//! granted, expired and fenced, and (read from the store at scrape time) jobs by state,
//! workers alive and attempts ended per reason. Served as text on `GET /metrics` by a tiny HTTP/1.1 responder.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;

use crate::lease::Clock;
use crate::records::GroupBy;
use crate::store::Store;

/// Upper bounds of the latency histogram buckets, in seconds.
const BUCKETS: [f64; 9] = [0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 1.0];

#[derive(Debug, Default, Clone)]
struct Histogram {
    counts: [u64; BUCKETS.len()],
    count: u64,
    sum: f64,
}

/// The coordinator's counters.
#[derive(Debug, Default)]
pub struct Metrics {
    rpcs: Mutex<BTreeMap<&'static str, Histogram>>,
    /// Leases handed out.
    pub leases_granted: AtomicU64,
    /// Leases the reaper expired.
    pub leases_expired: AtomicU64,
    /// Pauses of the coordinator process noticed (each gave live leases a grace window).
    pub stalls: AtomicU64,
    /// Requests (or items of a request) refused by fencing.
    pub fenced: AtomicU64,
    /// SLURM commands the poller ran.
    pub slurm_calls: SlurmCalls,
}

/// SLURM commands the lost-attempt poller (`slurm.rs`) ran, by command (Prometheus:
/// `goodbody_slurm_calls_total`).
#[derive(Debug, Default)]
pub struct SlurmCalls {
    /// `sacct` calls.
    pub sacct: AtomicU64,
    /// `scontrol` calls.
    pub scontrol: AtomicU64,
}

/// Records one RPC's latency when dropped.
pub struct Timer<'a> {
    metrics: &'a Metrics,
    method: &'static str,
    start: Instant,
}

impl Drop for Timer<'_> {
    fn drop(&mut self) {
        let secs = self.start.elapsed().as_secs_f64();
        let mut rpcs = self.metrics.rpcs.lock().unwrap_or_else(|p| p.into_inner());
        let h = rpcs.entry(self.method).or_default();
        h.count += 1;
        h.sum += secs;
        for (i, b) in BUCKETS.iter().enumerate() {
            if secs <= *b {
                h.counts[i] += 1;
            }
        }
    }
}

impl Metrics {
    /// Starts timing one RPC.
    pub fn time(&self, method: &'static str) -> Timer<'_> {
        Timer {
            metrics: self,
            method,
            start: Instant::now(),
        }
    }

    /// Adds to a counter.
    pub fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }

    /// The metrics in Prometheus text format.
    pub async fn render(&self, store: &Store, clock: &dyn Clock, alive_within_ms: i64) -> String {
        let mut s = String::new();
        if let Ok(st) = store
            .status(GroupBy::Phase, alive_within_ms, clock.now_ms())
            .await
        {
            s.push_str(
                "# HELP goodbody_jobs Jobs by phase and state.\n# TYPE goodbody_jobs gauge\n",
            );
            for g in &st.groups {
                for (state, n) in [
                    ("pending", g.pending),
                    ("leased", g.leased),
                    ("done", g.done),
                    ("failed", g.failed),
                ] {
                    s.push_str(&format!(
                        "goodbody_jobs{{phase=\"{}\",state=\"{state}\"}} {n}\n",
                        g.group
                    ));
                }
            }
            s.push_str(&format!("# HELP goodbody_workers_alive Workers seen recently.\n# TYPE goodbody_workers_alive gauge\ngoodbody_workers_alive {}\n", st.workers_alive));
            s.push_str(&format!("# HELP goodbody_wasted_seconds Work lost to expired leases.\n# TYPE goodbody_wasted_seconds gauge\ngoodbody_wasted_seconds {}\n", st.wasted_cpu_seconds));
            // From the database, so it counts every attempt of the campaign (and survives
            // a restart of the coordinator); resubmission does not forget them either.
            s.push_str("# HELP goodbody_attempts_ended_total Attempts that ended without a result, by reason.\n# TYPE goodbody_attempts_ended_total counter\n");
            for c in &st.reasons {
                s.push_str(&format!(
                    "goodbody_attempts_ended_total{{reason=\"{}\"}} {}\n",
                    c.reason.name(),
                    c.attempts
                ));
            }
        }
        for (name, help, v) in [
            (
                "goodbody_leases_granted_total",
                "Leases handed out.",
                &self.leases_granted,
            ),
            (
                "goodbody_leases_expired_total",
                "Leases expired by the reaper.",
                &self.leases_expired,
            ),
            (
                "goodbody_stalls_total",
                "Pauses of the coordinator noticed (each gave live leases a grace window).",
                &self.stalls,
            ),
            (
                "goodbody_fenced_total",
                "Requests refused by lease fencing.",
                &self.fenced,
            ),
        ] {
            s.push_str(&format!(
                "# HELP {name} {help}\n# TYPE {name} counter\n{name} {}\n",
                v.load(Ordering::Relaxed)
            ));
        }
        s.push_str("# HELP goodbody_slurm_calls_total SLURM commands run by the lost-attempt poller.\n# TYPE goodbody_slurm_calls_total counter\n");
        for (command, v) in [
            ("sacct", &self.slurm_calls.sacct),
            ("scontrol", &self.slurm_calls.scontrol),
        ] {
            s.push_str(&format!(
                "goodbody_slurm_calls_total{{command=\"{command}\"}} {}\n",
                v.load(Ordering::Relaxed)
            ));
        }
        let g = store.group_stats();
        for (name, help, v) in [
            (
                "goodbody_store_groups_total",
                "Group-commit transactions of acquire and complete requests.",
                g.groups,
            ),
            (
                "goodbody_store_grouped_requests_total",
                "Requests carried by those transactions.",
                g.requests,
            ),
            (
                "goodbody_store_groups_retried_alone_total",
                "Groups that failed whole and were retried request by request.",
                g.retried_alone,
            ),
        ] {
            s.push_str(&format!(
                "# HELP {name} {help}\n# TYPE {name} counter\n{name} {v}\n"
            ));
        }
        s.push_str("# HELP goodbody_rpc_duration_seconds RPC latency.\n# TYPE goodbody_rpc_duration_seconds histogram\n");
        let rpcs = self.rpcs.lock().unwrap_or_else(|p| p.into_inner()).clone();
        for (method, h) in rpcs {
            for (i, b) in BUCKETS.iter().enumerate() {
                s.push_str(&format!(
                    "goodbody_rpc_duration_seconds_bucket{{method=\"{method}\",le=\"{b}\"}} {}\n",
                    h.counts[i]
                ));
            }
            s.push_str(&format!(
                "goodbody_rpc_duration_seconds_bucket{{method=\"{method}\",le=\"+Inf\"}} {}\n",
                h.count
            ));
            s.push_str(&format!(
                "goodbody_rpc_duration_seconds_sum{{method=\"{method}\"}} {}\n",
                h.sum
            ));
            s.push_str(&format!(
                "goodbody_rpc_duration_seconds_count{{method=\"{method}\"}} {}\n",
                h.count
            ));
        }
        s
    }
}

/// Serves `GET /metrics` on `listener` until `stop` turns true. A failed accept (out of
/// file descriptors, say) is logged and retried after a pause, never in a busy loop.
pub async fn serve(
    listener: TcpListener,
    metrics: Arc<Metrics>,
    store: Store,
    clock: Arc<dyn Clock>,
    alive_within_ms: i64,
    mut stop: tokio::sync::watch::Receiver<bool>,
) {
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = stop.wait_for(|s| *s) => return,
        };
        let mut sock = match accepted {
            Ok((sock, _)) => sock,
            Err(e) => {
                tracing::warn!(error = %e, "metrics: accept failed; pausing");
                tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                continue;
            }
        };
        let (metrics, store, clock) = (metrics.clone(), store.clone(), clock.clone());
        tokio::spawn(async move {
            let mut buf = [0u8; 2048];
            let n =
                match tokio::time::timeout(std::time::Duration::from_secs(5), sock.read(&mut buf))
                    .await
                {
                    Ok(Ok(n)) => n,
                    _ => return,
                };
            let req = String::from_utf8_lossy(&buf[..n]);
            let (status, body) = if req.starts_with("GET /metrics") {
                (
                    "200 OK",
                    metrics
                        .render(&store, clock.as_ref(), alive_within_ms)
                        .await,
                )
            } else {
                ("404 Not Found", "try /metrics\n".to_string())
            };
            let resp = format!(
                "HTTP/1.1 {status}\r\nContent-Type: text/plain; version=0.0.4\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
            let _ = sock.write_all(resp.as_bytes()).await;
            let _ = sock.shutdown().await;
        });
    }
}
