//! The dashboard's pages and its API, each one bounded read of the store rendered as
//! HTML. Every number a page shows carries `data-field` naming where it comes from in
//! `coordctl status --json` (`jobs.done`, `workers_alive`, ...), so that a test can hold
//! the page against the command.

use std::fmt::Write;
use std::sync::Arc;

use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};

use super::charts::bars;
use super::html::{escape, page};
use super::Dashboard;
use crate::error::CoordError;
use crate::millis::Millis;
use crate::records::{GroupBy, StateCounts, StatusSummary};

/// Rows per page of a list.
const PAGE_ROWS: u32 = 100;
/// Minutes of throughput the overview draws.
const THROUGHPUT_MINUTES: u32 = 60;

/// A store failure as an HTTP answer: a missing job is 404, anything else 500.
pub(super) fn failure(e: CoordError) -> Response {
    let status = match e {
        CoordError::NotFound(_) => StatusCode::NOT_FOUND,
        _ => StatusCode::INTERNAL_SERVER_ERROR,
    };
    (
        status,
        Html(format!(
            "<!doctype html><title>goodbody</title><p class=\"error\">{}</p>\n",
            escape(&e.to_string())
        )),
    )
        .into_response()
}

/// A page of a list (`?page=N`, from 0).
#[derive(Debug, serde::Deserialize)]
pub(super) struct PageQuery {
    page: Option<u32>,
}

impl PageQuery {
    fn offset(&self) -> u32 {
        self.page.unwrap_or(0).saturating_mul(PAGE_ROWS)
    }
}

fn pager(path: &str, q: &PageQuery, shown: usize, total: u64) -> String {
    let page = q.page.unwrap_or(0);
    let first = u64::from(q.offset());
    let mut s = format!(
        "<div class=\"pager\"><span>{}–{} of {total}</span>",
        if shown == 0 { 0 } else { first + 1 },
        first + shown as u64
    );
    if page > 0 {
        let _ = write!(s, "<a href=\"{path}?page={}\">newer</a>", page - 1);
    }
    if first + (shown as u64) < total {
        let _ = write!(s, "<a href=\"{path}?page={}\">more</a>", page + 1);
    }
    s.push_str("</div>");
    s
}

fn card(label: &str, field: &str, value: &str) -> String {
    format!("<div class=\"card\"><div class=\"value\" data-field=\"{field}\">{}</div><div class=\"label\">{label}</div></div>", escape(value))
}

fn counts_table(title: &str, field: &str, groups: &[StateCounts], total: &StateCounts) -> String {
    let mut s = format!(
        "<table data-table=\"{field}\"><thead><tr><th class=\"text\">{title}</th><th>pending</th><th>leased</th><th>done</th><th>failed</th></tr></thead><tbody>"
    );
    for g in groups.iter().chain(std::iter::once(total)) {
        let _ = write!(
            s,
            "<tr data-group=\"{g}\"><td class=\"text\">{g}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            g.pending,
            g.leased,
            g.done,
            g.failed,
            g = escape(&g.group)
        );
    }
    s.push_str("</tbody></table>");
    s
}

/// CPU-hours, with digits enough to show a small campaign's minutes.
fn hours(seconds: f64) -> String {
    let h = seconds / 3600.0;
    if h >= 1.0 || h == 0.0 {
        format!("{h:.2}")
    } else {
        format!("{h:.4}")
    }
}

fn eta(s: &StatusSummary) -> String {
    match s.eta_seconds {
        Some(e) if e < 120.0 => format!("{e:.0} s"),
        Some(e) if e < 7200.0 => format!("{:.0} min", e / 60.0),
        Some(e) => format!("{:.1} h", e / 3600.0),
        None => "unknown".into(),
    }
}

/// How long ago `then_ms` was, in words.
fn ago(now: Millis, then_ms: i64) -> String {
    let s = ((now - Millis::new(then_ms)).get().max(0) / 1000) as u64;
    match s {
        0..=119 => format!("{s} s ago"),
        120..=7199 => format!("{} min ago", s / 60),
        _ => format!("{} h ago", s / 3600),
    }
}

/// `GET /`: job counts per phase and per method or variant, throughput over the last
/// hour, ETA, CPU-hours spent and lost, attempts ended per reason.
pub(super) async fn overview(State(d): State<Arc<Dashboard>>) -> Response {
    let now = d.clock.now_ms();
    let (by_phase, by_method, minutes) = match tokio::try_join!(
        d.fresh
            .status(&d.store, GroupBy::Phase, d.alive_within_ms, now),
        d.fresh
            .status(&d.store, GroupBy::Method, d.alive_within_ms, now),
        d.fresh
            .results_per_minute(&d.store, THROUGHPUT_MINUTES, now),
    ) {
        Ok(v) => v,
        Err(e) => return failure(e),
    };
    let s = &by_phase;
    let mut body = String::from("<div class=\"cards\">");
    for (label, field, value) in [
        ("pending", "jobs.pending", s.jobs.pending.to_string()),
        ("leased", "jobs.leased", s.jobs.leased.to_string()),
        ("done", "jobs.done", s.jobs.done.to_string()),
        ("failed", "jobs.failed", s.jobs.failed.to_string()),
        (
            "workers alive",
            "workers_alive",
            s.workers_alive.to_string(),
        ),
        (
            "results in the last minute",
            "completions_per_minute",
            format!("{:.0}", s.completions_per_minute),
        ),
        ("ETA", "eta_seconds", eta(s)),
        ("CPU-hours spent", "cpu_seconds", hours(s.cpu_seconds)),
        (
            "CPU-hours lost to expired leases",
            "wasted_cpu_seconds",
            hours(s.wasted_cpu_seconds),
        ),
        ("preemptions", "preemptions", s.preemptions.to_string()),
        ("expired leases", "expirations", s.expirations.to_string()),
        ("error attempts", "attempts", s.attempts.to_string()),
    ] {
        body.push_str(&card(label, field, &value));
    }
    body.push_str("</div><h2>By phase</h2>");
    body.push_str(&counts_table("phase", "phase", &s.groups, &s.jobs));
    body.push_str("<h2>By method or variant</h2>");
    body.push_str(&counts_table(
        "method",
        "method",
        &by_method.groups,
        &by_method.jobs,
    ));
    body.push_str("<h2>Results per minute, last hour</h2>");
    let first_minute = (now.get() / 60_000 - i64::from(THROUGHPUT_MINUTES) + 1) * 60_000;
    let points: Vec<(String, f64)> = (0..THROUGHPUT_MINUTES)
        .map(|i| {
            let m = first_minute + i64::from(i) * 60_000;
            let n = minutes
                .iter()
                .find(|c| c.minute_ms == m)
                .map_or(0, |c| c.results);
            (format!("{} min ago", THROUGHPUT_MINUTES - 1 - i), n as f64)
        })
        .collect();
    body.push_str(&bars(&points, 720, 120));
    body.push_str(
        "<h2>Attempts that ended without a result</h2><table data-table=\"reasons\"><tbody>",
    );
    for r in &s.reasons {
        let _ = write!(
            body,
            "<tr><td class=\"text\">{}</td><td data-field=\"reasons.{0}\">{}</td></tr>",
            r.reason, r.attempts
        );
    }
    body.push_str("</tbody></table>");
    page("Overview", "/", &body).into_response()
}

/// `GET /workers?page=N`: host, SLURM job and array task, restart count, threads, last
/// heartbeat and the jobs each worker holds, newest workers first.
pub(super) async fn workers(
    State(d): State<Arc<Dashboard>>,
    Query(q): Query<PageQuery>,
) -> Response {
    let now = d.clock.now_ms();
    let (list, total) = match d
        .store
        .workers_page(q.offset(), PAGE_ROWS, d.alive_within_ms, now)
        .await
    {
        Ok(v) => v,
        Err(e) => return failure(e),
    };
    let mut body = pager("/workers", &q, list.len(), total);
    body.push_str(
        "<table data-table=\"workers\"><thead><tr><th>worker</th><th class=\"text\">host</th><th class=\"text\">SLURM job</th>\
         <th class=\"text\">array task</th><th>restarts</th><th>threads</th><th class=\"text\">last heartbeat</th><th>leases</th>\
         <th class=\"text\">jobs</th></tr></thead><tbody>",
    );
    for v in &list {
        let w = &v.worker;
        let r = &w.registration;
        let slurm = |s: &str| {
            if s.is_empty() {
                "—".to_string()
            } else {
                escape(s)
            }
        };
        let task = if r.slurm.array_job_id.is_empty() {
            "—".to_string()
        } else {
            format!(
                "{}_{}",
                escape(&r.slurm.array_job_id),
                escape(&r.slurm.array_task_id)
            )
        };
        let jobs: Vec<String> = v
            .jobs
            .iter()
            .map(|j| format!("<a href=\"/jobs/{j}\">{j}</a>"))
            .collect();
        let _ = write!(
            body,
            "<tr data-worker=\"{}\" class=\"{}\"><td>{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td class=\"text\">{task}</td>\
             <td>{}</td><td>{}</td><td class=\"text\">{}</td><td data-field=\"leases\">{}</td><td class=\"text\">{}</td></tr>",
            w.worker_id,
            if w.alive { "alive" } else { "gone muted" },
            w.worker_id,
            escape(&r.host),
            slurm(&r.slurm.job_id),
            r.slurm.restart_count,
            r.threads,
            ago(now, w.last_seen_ms),
            w.leases,
            jobs.join(" ")
        );
    }
    body.push_str("</tbody></table>");
    page("Workers", "/workers", &body).into_response()
}

/// `GET /failures?page=N`: attempts per reason, jobs by their latest reason and by their
/// latest error, and the jobs that had trouble, each linked to its whole history.
pub(super) async fn failures(
    State(d): State<Arc<Dashboard>>,
    Query(q): Query<PageQuery>,
) -> Response {
    let now = d.clock.now_ms();
    let (by_reason, errors, (jobs, total)) = match tokio::try_join!(
        d.fresh
            .status(&d.store, GroupBy::Reason, d.alive_within_ms, now),
        d.store.error_groups(),
        d.store.troubled_jobs(q.offset(), PAGE_ROWS),
    ) {
        Ok(v) => v,
        Err(e) => return failure(e),
    };
    let mut body =
        String::from("<h2>Attempts ended, by reason</h2><table data-table=\"reasons\"><tbody>");
    for r in &by_reason.reasons {
        let _ = write!(
            body,
            "<tr><td class=\"text\">{}</td><td data-field=\"reasons.{0}\">{}</td></tr>",
            r.reason, r.attempts
        );
    }
    body.push_str("</tbody></table><h2>Jobs by their latest reason</h2>");
    body.push_str(&counts_table(
        "latest reason",
        "reason",
        &by_reason.groups,
        &by_reason.jobs,
    ));
    body.push_str("<h2>Jobs by their latest error</h2>");
    if errors.is_empty() {
        body.push_str("<p class=\"muted\">No job has reported an error.</p>");
    } else {
        body.push_str("<table data-table=\"errors\"><thead><tr><th class=\"text\">error</th><th>jobs</th><th>first</th></tr></thead><tbody>");
        for g in &errors {
            let _ = write!(
                body,
                "<tr><td class=\"text\">{}</td><td>{}</td><td><a href=\"/jobs/{2}\">{2}</a></td></tr>",
                escape(&g.error),
                g.jobs,
                g.first_job
            );
        }
        body.push_str("</tbody></table>");
    }
    body.push_str("<h2>Jobs that had trouble</h2>");
    body.push_str(&pager("/failures", &q, jobs.len(), total));
    body.push_str(
        "<table data-table=\"troubled\"><thead><tr><th>job</th><th class=\"text\">key</th><th class=\"text\">state</th><th>attempts</th>\
         <th class=\"text\">latest reason</th><th class=\"text\">latest error</th></tr></thead><tbody>",
    );
    for j in &jobs {
        let _ = write!(
            body,
            "<tr><td><a href=\"/jobs/{0}\">{0}</a></td><td class=\"text\">{1}</td><td class=\"text\">{2}</td><td>{3}</td><td class=\"text\">{4}</td><td class=\"text\">{5}</td></tr>",
            j.job_id,
            escape(&j.key),
            escape(j.state.name()),
            j.attempts,
            j.last_reason.map(|r| r.to_string()).unwrap_or_default(),
            escape(j.last_error.as_deref().unwrap_or(""))
        );
    }
    body.push_str("</tbody></table>");
    page("Failures", "/failures", &body).into_response()
}

/// `GET /jobs/ID`: one job's every attempt — leases, workers, hosts, how each ended.
pub(super) async fn job(State(d): State<Arc<Dashboard>>, Path(id): Path<u64>) -> Response {
    let h = match crate::convert::id(id) {
        Ok(id) => d.store.job_history(id).await,
        Err(e) => Err(e),
    };
    let h = match h {
        Ok(h) => h,
        Err(e) => return failure(e),
    };
    let mut body = format!(
        "<div class=\"cards\">{}{}{}{}{}</div>",
        card("state", "state", h.state.name()),
        card("phase", "phase", h.phase.name()),
        card("error attempts", "attempts", &h.attempts.to_string()),
        card("preemptions", "preemptions", &h.preemptions.to_string()),
        card("lost leases", "expirations", &h.expirations.to_string()),
    );
    let _ = write!(
        body,
        "<p class=\"text\"><code>{}</code></p>",
        escape(&h.key)
    );
    if let Some(e) = &h.last_error {
        let _ = write!(body, "<p class=\"error\">Latest error: {}</p>", escape(e));
    }
    body.push_str(
        "<h2>Attempts</h2><table data-table=\"attempts\"><thead><tr><th>lease</th><th>attempt</th><th>worker</th><th class=\"text\">host</th>\
         <th class=\"text\">SLURM job</th><th class=\"text\">state</th><th class=\"text\">reason</th><th class=\"text\">message</th>\
         <th class=\"text\">granted</th><th class=\"text\">ended</th></tr></thead><tbody>",
    );
    let now = d.clock.now_ms();
    for a in &h.history {
        let _ = write!(
            body,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td>\
             <td class=\"text\">{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td></tr>",
            a.lease_id,
            a.attempt,
            a.worker_id,
            escape(&a.host),
            escape(&a.slurm.job_id),
            escape(a.state.name()),
            a.reason.map(|r| r.to_string()).unwrap_or_default(),
            escape(a.message.as_deref().unwrap_or("")),
            ago(now, a.granted_ms),
            a.ended_ms.map(|t| ago(now, t)).unwrap_or_default()
        );
    }
    body.push_str("</tbody></table>");
    page(&format!("Job {id}"), "", &body).into_response()
}

/// `GET /api/status`: the JSON of `coordctl status --json` (as of at most a second ago).
pub(super) async fn api_status(State(d): State<Arc<Dashboard>>) -> Response {
    match d
        .fresh
        .status(
            &d.store,
            GroupBy::Phase,
            d.alive_within_ms,
            d.clock.now_ms(),
        )
        .await
    {
        Ok(s) => match serde_json::to_string_pretty(&s) {
            Ok(text) => ([(header::CONTENT_TYPE, "application/json")], text + "\n").into_response(),
            Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
        },
        Err(e) => failure(e),
    }
}
