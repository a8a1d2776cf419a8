//! A follower of the results, as Python's `Campaign.stream` follows a running campaign:
//! `ResultsSince` from its position until a read comes back short, either at every tick
//! ([`Pace::Every`], the stream before it long-polled) or at once again, each read
//! waiting on the coordinator for the next commit ([`Pace::Wait`], the stream now); and,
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

/// How the follower paces its reads.
#[derive(Debug, Clone, Copy)]
pub enum Pace {
    /// A tick every so often, each reading at once (`--follow-poll`).
    Every(Duration),
    /// Reads one after another, each waiting up to this long for the next result
    /// (`--follow-wait`).
    Wait(Duration),
}

/// Follows the coordinator at `url` at `pace` until `stop`, then reads what is left
/// (without waiting), so that every result stored is counted once.
pub async fn follow(
    url: String,
    pace: Pace,
    mut stop: watch::Receiver<bool>,
) -> anyhow::Result<Followed> {
    let mut source = Source::connect_to(&url, None, None)?;
    let mut tick = match pace {
        Pace::Every(period) => {
            let mut t = tokio::time::interval(period);
            t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            Some(t)
        }
        Pace::Wait(_) => None,
    };
    let mut seen = Followed::default();
    let mut cursor = 0;
    let mut asked = None;
    'reads: loop {
        let stopping = match tick.as_mut() {
            Some(tick) => tokio::select! {
                _ = tick.tick() => false,
                _ = stop.wait_for(|s| *s) => true,
            },
            None => *stop.borrow(),
        };
        let wait = match pace {
            Pace::Wait(wait) if !stopping => wait,
            _ => Duration::ZERO,
        };
        let mut new = 0;
        loop {
            let batch = tokio::select! {
                batch = source.results_since(cursor, MAX_RESULTS, wait) => batch?,
                // A read waiting when the run ends is dropped; the last read follows.
                _ = stop.wait_for(|s| *s), if !stopping => continue 'reads,
            };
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
