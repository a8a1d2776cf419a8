//! A follower of the results, as Python's `Campaign.stream` follows a running campaign:
//! at every tick `ResultsSince` from its position until a read comes back short, and,
//! when nothing new came, at most once a second a `Status` (the stream asks whether the
//! campaign is done). What it costs the
//! coordinator is the bench's completions per second against a run without it; how
//! soon it sees a result is the lag from the result's storing time to its arrival here.

use std::time::{Duration, Instant};

use goodbody_coordinator::lease::{Clock, SystemClock};
use goodbody_coordinator::records::GroupBy;
use goodbody_coordinator::store::views::MAX_RESULTS;
use tokio::sync::watch;

use crate::source::Source;

/// What the follower saw.
#[derive(Debug, Default)]
pub struct Followed {
    /// Ticks (each a status and one or more reads).
    pub polls: usize,
    /// Results read.
    pub rows: usize,
    /// Statuses asked (after a read that found nothing new, at most one a second).
    pub statuses: usize,
    /// Per result, ms from its storing to its arrival here, sorted.
    pub lag_ms: Vec<f64>,
}

/// Follows the coordinator at `url` `hz` times a second until `stop`, then reads what is
/// left, so that every result stored is counted once.
pub async fn follow(
    url: String,
    hz: f64,
    mut stop: watch::Receiver<bool>,
) -> anyhow::Result<Followed> {
    let mut source = Source::connect_to(&url, None, None)?;
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut seen = Followed::default();
    let mut cursor = 0;
    let mut asked = None;
    loop {
        let stopping = tokio::select! {
            _ = tick.tick() => false,
            _ = stop.wait_for(|s| *s) => true,
        };
        let mut new = 0;
        loop {
            let batch = source.results_since(cursor, MAX_RESULTS).await?;
            let now = SystemClock.now_ms();
            // Lag counts only what arrived while the run went on.
            if !stopping {
                seen.lag_ms.extend(
                    batch
                        .iter()
                        .map(|(_, r)| (now.get() - r.stored_ms).max(0) as f64),
                );
            }
            seen.rows += batch.len();
            new += batch.len();
            if let Some((order, _)) = batch.last() {
                cursor = *order;
            }
            if batch.len() < MAX_RESULTS as usize {
                break;
            }
        }
        // As the stream: nothing new, and a second since it last asked, it asks whether
        // the campaign is done.
        if !stopping
            && new == 0
            && asked.is_none_or(|t: Instant| t.elapsed() >= Duration::from_secs(1))
        {
            source.status(GroupBy::Phase).await?;
            asked = Some(Instant::now());
            seen.statuses += 1;
        }
        seen.polls += 1;
        if stopping {
            seen.lag_ms.sort_by(f64::total_cmp);
            return Ok(seen);
        }
    }
}
