//! Prometheus metrics of the coordinator: RPC counts and latency histograms, leases
//! granted, expired and fenced, and (read from the store at scrape time) jobs by state,
//! workers alive and attempts ended per reason. Served as text on `GET /metrics`
//! over the HTTP layer the dashboard uses (`http.rs`), behind the campaign's token.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::extract::{ConnectInfo, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use std::net::SocketAddr;
use tokio::net::TcpListener;

use crate::connections::{Capped, Limits};
use crate::dashboard::Slot;
use crate::lease::Clock;
use crate::millis::Millis;
use crate::records::{GroupBy, StatusSummary};
use crate::store::{GroupStats, Reader, Store};
use crate::token::{Check, Guesses};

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
    pub fn render(&self, status: Option<&StatusSummary>, g: GroupStats) -> String {
        let mut s = String::new();
        if let Some(st) = status {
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

/// What a scrape reads: the counters, the writer's group statistics (kept in memory),
/// and the job counts from a read-only store, computed at most once a second.
pub struct Scrape {
    metrics: Arc<Metrics>,
    writer: Store,
    reader: Reader,
    clock: Arc<dyn Clock>,
    alive_within_ms: Millis,
    /// `Bearer` and each token that may scrape (the admin's, the dashboard's).
    tokens: Vec<Vec<u8>>,
    guesses: Arc<Guesses>,
    counted: Slot<StatusSummary>,
}

impl Scrape {
    /// The sources of a scrape; `tokens` (the campaign's and the dashboard's), when set,
    /// guard it.
    pub fn new(
        metrics: Arc<Metrics>,
        writer: Store,
        reader: Reader,
        tokens: [Option<String>; 2],
        guesses: Arc<Guesses>,
        clock: Arc<dyn Clock>,
        alive_within_ms: Millis,
    ) -> Self {
        Self {
            metrics,
            writer,
            reader,
            clock,
            alive_within_ms,
            tokens: tokens
                .into_iter()
                .flatten()
                .map(|t| format!("Bearer {t}").into_bytes())
                .collect(),
            guesses,
            counted: Slot::new(),
        }
    }

    async fn status(&self) -> Option<StatusSummary> {
        let now = self.clock.now_ms();
        if let Some(s) = self.counted.get(now) {
            return Some(s);
        }
        let s = self
            .reader
            .status(GroupBy::Phase, self.alive_within_ms, now)
            .await
            .ok()?;
        self.counted.put(now, &s);
        Some(s)
    }
}

/// Where metrics may be served: as the dashboard, off a loopback address only with a
/// token.
pub fn may_serve(addr: SocketAddr, token: Option<&str>) -> Result<(), String> {
    if token.is_none() && !addr.ip().is_loopback() {
        return Err(format!(
            "refusing to serve metrics on non-loopback address {addr} without a token (--token-file or GOODBODY_TOKEN)"
        ));
    }
    Ok(())
}

/// Serves `GET /metrics` on `listener` until `stop` turns true. With a token, a scrape
/// must carry it as `Authorization: Bearer` (Prometheus's `authorization` setting);
/// the job counts come from `reader`, never the writer's connection, and are computed
/// at most once a second however often the endpoint is scraped. The listener has the
/// HTTP bounds of `connections.rs`.
pub async fn serve(
    listener: TcpListener,
    scrape: Scrape,
    mut stop: tokio::sync::watch::Receiver<bool>,
) {
    let scrape = Arc::new(scrape);
    let router = Router::new()
        .route("/metrics", get(scrape_metrics))
        .fallback(|| async { (StatusCode::NOT_FOUND, "try /metrics\n") })
        .with_state(scrape);
    let listener = Capped::new(listener, Limits::metrics(crate::limits::open_files()));
    crate::http::serve(listener, router, None, async move {
        let _ = stop.wait_for(|s| *s).await;
    })
    .await;
}

async fn scrape_metrics(
    State(scrape): State<Arc<Scrape>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
) -> Response {
    if !scrape.tokens.is_empty() {
        let expected: Vec<&[u8]> = scrape.tokens.iter().map(Vec::as_slice).collect();
        let given = headers
            .get(header::AUTHORIZATION)
            .map_or(&[][..], |v| v.as_bytes());
        let check =
            scrape
                .guesses
                .check_any(Some(peer.ip()), given, &expected, std::time::Instant::now());
        if check == Check::TooMany {
            return (
                StatusCode::TOO_MANY_REQUESTS,
                [(header::RETRY_AFTER, "1")],
                "too many wrong tokens from this address; try again in a second\n",
            )
                .into_response();
        }
        if check == Check::Wrong {
            return (
                StatusCode::UNAUTHORIZED,
                [(header::WWW_AUTHENTICATE, "Bearer")],
                "the metrics need the campaign's token as Authorization: Bearer\n",
            )
                .into_response();
        }
    }
    let status = scrape.status().await;
    let body = scrape
        .metrics
        .render(status.as_ref(), scrape.writer.group_stats());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], body).into_response()
}
