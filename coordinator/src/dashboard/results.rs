//! The results page: figures of the results as they arrive — the sweep's `M_L` and
//! `M_CI` over the sensor positions as it fills, `M_L` against `M_CI`, evaluations to
//! success against `M_L` per method, the co-optimization curves.
//!
//! The figures are drawn by `figures.rs` from the report's reductions; this module
//! feeds them. Each request reads at most
//! [`MAX_RESULTS`](crate::store::views::MAX_RESULTS) results stored since the last one
//! read (one range of the results' storing order), so the page costs the same at any
//! campaign size and catches up over a few refreshes; the figures keep what they need of
//! every result (a few numbers per job), so nothing is read twice. Parsing and drawing
//! run on the blocking pool, never on the runtime's threads, and are redone only when
//! new results came.

use std::fmt::Write;
use std::sync::Arc;

use axum::extract::State;
use axum::response::{IntoResponse, Response};

use super::figures::{Figure, LiveFigures};
use super::html::{escape, page};
use super::Dashboard;
use crate::records::ResultRecord;

/// Results read per request.
const BATCH: u32 = 5_000;

/// Where the page is in the results, and the figures last drawn.
struct Feed {
    cursor: u64,
    taken: u64,
    drawn: Option<Arc<Vec<Figure>>>,
}

/// The results page's state.
pub(super) struct Live {
    figures: Arc<LiveFigures>,
    feed: tokio::sync::Mutex<Feed>,
}

impl Live {
    pub(super) fn new() -> Self {
        Self {
            figures: Arc::new(LiveFigures::new()),
            feed: tokio::sync::Mutex::new(Feed {
                cursor: 0,
                taken: 0,
                drawn: None,
            }),
        }
    }
}

/// `GET /results`.
pub(super) async fn results(State(d): State<Arc<Dashboard>>) -> Response {
    let live = &d.live;
    let mut feed = live.feed.lock().await;
    let batch = match d.store.results_since(feed.cursor, BATCH).await {
        Ok(b) => b,
        Err(e) => return super::pages::failure(e),
    };
    let behind = batch.len() as u32 == BATCH;
    if let Some((order, _)) = batch.last() {
        feed.cursor = *order;
        feed.taken += batch.len() as u64;
    }
    // Drawn again only when results came (or the first time).
    if !batch.is_empty() || feed.drawn.is_none() {
        let figures = live.figures.clone();
        let records: Vec<ResultRecord> = batch.into_iter().map(|(_, r)| r).collect();
        let drawn = tokio::task::spawn_blocking(move || {
            if !records.is_empty() {
                figures.add(&records);
            }
            figures.draw()
        })
        .await;
        match drawn {
            Ok(f) => feed.drawn = Some(Arc::new(f)),
            Err(e) => {
                return (
                    axum::http::StatusCode::INTERNAL_SERVER_ERROR,
                    format!("drawing failed: {e}"),
                )
                    .into_response()
            }
        }
    }
    let drawn = feed.drawn.clone().unwrap_or_default();
    let taken = feed.taken;
    drop(feed);
    let mut body = format!(
        "<p>Drawn from <span data-field=\"results.drawn\">{taken}</span> results{}.</p>",
        if behind {
            " so far (catching up: more at the next refresh)"
        } else {
            ""
        }
    );
    for f in drawn.iter() {
        let _ = write!(
            body,
            "<figure class=\"figure\"><figcaption>{}</figcaption>{}</figure>",
            escape(&f.title),
            strip_prolog(&f.svg)
        );
    }
    page("Results", "/results", &body).into_response()
}

/// An SVG document as an element to put inside HTML (without its XML declaration).
fn strip_prolog(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}
