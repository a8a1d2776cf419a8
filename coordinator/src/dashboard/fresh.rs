//! What the dashboard's pages count, computed at most once a second however often they
//! are asked for. A page polled ten times a second by several browsers and scripts would
//! otherwise walk the job index tens of times a second — CPU the campaign's writer needs
//! on a coordinator host of two cores (measured: a quarter of `coordctl bench`'s
//! completions lost at 10 fetches/s of the overview and the API each). Numbers on a page
//! are therefore at most [`FRESH_MS`] old; the pages refresh every 3 s anyway.

use std::sync::Mutex;

use crate::error::CoordResult;
use crate::millis::Millis;
use crate::records::{GroupBy, MinuteCount, StatusSummary};
use crate::store::Reader;

/// How old a count may be when it is shown, in milliseconds.
pub const FRESH_MS: Millis = Millis::from_secs(1);

/// One value and when it was computed (also the metrics endpoint's job counts).
pub(crate) struct Slot<T>(Mutex<Option<(Millis, T)>>);

impl<T: Clone> Slot<T> {
    pub(crate) fn new() -> Self {
        Slot(Mutex::new(None))
    }

    pub(crate) fn get(&self, now: Millis) -> Option<T> {
        let slot = self.0.lock().ok()?;
        slot.as_ref()
            .filter(|(at, _)| (Millis::ZERO..FRESH_MS).contains(&(now - *at)))
            .map(|(_, v)| v.clone())
    }

    pub(crate) fn put(&self, now: Millis, v: &T) {
        if let Ok(mut slot) = self.0.lock() {
            *slot = Some((now, v.clone()));
        }
    }
}

/// The counts the pages show, each recomputed when older than [`FRESH_MS`].
pub(super) struct Fresh {
    by_phase: Slot<StatusSummary>,
    by_method: Slot<StatusSummary>,
    by_reason: Slot<StatusSummary>,
    by_design: Slot<StatusSummary>,
    minutes: Slot<Vec<MinuteCount>>,
}

impl Fresh {
    pub(super) fn new() -> Self {
        Self {
            by_phase: Slot::new(),
            by_method: Slot::new(),
            by_reason: Slot::new(),
            by_design: Slot::new(),
            minutes: Slot::new(),
        }
    }

    /// `coordctl status --by BY` as of at most a second ago.
    pub(super) async fn status(
        &self,
        store: &Reader,
        by: GroupBy,
        alive_within_ms: Millis,
        now: Millis,
    ) -> CoordResult<StatusSummary> {
        let slot = match by {
            GroupBy::Phase => &self.by_phase,
            GroupBy::Method => &self.by_method,
            GroupBy::Reason => &self.by_reason,
            GroupBy::Design => &self.by_design,
        };
        if let Some(s) = slot.get(now) {
            return Ok(s);
        }
        let s = store.status(by, alive_within_ms, now).await?;
        slot.put(now, &s);
        Ok(s)
    }

    /// Results per minute over the last `minutes` minutes, as of at most a second ago.
    pub(super) async fn results_per_minute(
        &self,
        store: &Reader,
        minutes: u32,
        now: Millis,
    ) -> CoordResult<Vec<MinuteCount>> {
        if let Some(m) = self.minutes.get(now) {
            return Ok(m);
        }
        let m = store.results_per_minute(minutes, now).await?;
        self.minutes.put(now, &m);
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_is_served_for_a_second_then_recomputed() {
        let slot: Slot<u32> = Slot::new();
        assert_eq!(
            slot.get(Millis::new(1_000)),
            None,
            "nothing before the first computation"
        );
        slot.put(Millis::new(1_000), &7);
        assert_eq!(slot.get(Millis::new(1_000)), Some(7));
        assert_eq!(
            slot.get(Millis::new(1_999)),
            Some(7),
            "still fresh just under a second later"
        );
        assert_eq!(
            slot.get(Millis::new(2_000)),
            None,
            "a second old: recomputed"
        );
        assert_eq!(
            slot.get(Millis::new(999)),
            None,
            "a clock that went back does not serve a value from its future"
        );
        slot.put(Millis::new(2_000), &8);
        assert_eq!(slot.get(Millis::new(2_500)), Some(8));
    }
}
