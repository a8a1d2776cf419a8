//! Time as the coordinator keeps it: whole milliseconds, a moment (since the Unix epoch)
//! or a span, in a type of its own. Every time the store binds, every "now" its methods
//! take and every span of the lease policy is a [`Millis`], so that seconds (the CPU and
//! wall seconds of results, a worker's remaining seconds) can never be passed where
//! milliseconds are meant: `reap(now)` and `workers(alive_within, now)` took bare `i64`s
//! before.
//!
//! It binds to and decodes from its `INTEGER` column directly, as the ids do.

use std::ops::{Add, Div, Mul, Sub};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use sqlx::encode::IsNull;
use sqlx::error::BoxDynError;
use sqlx::sqlite::{Sqlite, SqliteTypeInfo, SqliteValueRef};
use sqlx::{Decode, Encode, Type};

/// Milliseconds: a moment since the Unix epoch, or a span.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Millis(i64);

impl Millis {
    /// The epoch, or no time at all.
    pub const ZERO: Millis = Millis(0);
    /// Later than any moment (a reap at `MAX` takes back every live lease).
    pub const MAX: Millis = Millis(i64::MAX);

    /// `ms` milliseconds.
    pub const fn new(ms: i64) -> Millis {
        Millis(ms)
    }

    /// `s` seconds.
    pub const fn from_secs(s: i64) -> Millis {
        Millis(s.saturating_mul(1000))
    }

    /// A span, saturating at [`Millis::MAX`].
    pub fn from_duration(d: Duration) -> Millis {
        Millis(i64::try_from(d.as_millis()).unwrap_or(i64::MAX))
    }

    /// The milliseconds as a number.
    pub const fn get(self) -> i64 {
        self.0
    }

    /// The span in seconds.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 / 1000.0
    }

    /// The span as a [`Duration`] (a negative span is none).
    pub fn as_duration(self) -> Duration {
        Duration::from_millis(u64::try_from(self.0).unwrap_or(0))
    }

    /// The larger of the two.
    pub fn max(self, other: Millis) -> Millis {
        Millis(self.0.max(other.0))
    }
}

impl Add for Millis {
    type Output = Millis;
    fn add(self, other: Millis) -> Millis {
        Millis(self.0.saturating_add(other.0))
    }
}

impl Sub for Millis {
    type Output = Millis;
    fn sub(self, other: Millis) -> Millis {
        Millis(self.0.saturating_sub(other.0))
    }
}

/// A span that many times over.
impl Mul<i64> for Millis {
    type Output = Millis;
    fn mul(self, n: i64) -> Millis {
        Millis(self.0.saturating_mul(n))
    }
}

/// A span in that many parts (0 parts: the span whole).
impl Div<i64> for Millis {
    type Output = Millis;
    fn div(self, n: i64) -> Millis {
        Millis(self.0.checked_div(n).unwrap_or(self.0))
    }
}

impl std::fmt::Display for Millis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ms", self.0)
    }
}

impl Type<Sqlite> for Millis {
    fn type_info() -> SqliteTypeInfo {
        <i64 as Type<Sqlite>>::type_info()
    }
    fn compatible(ty: &SqliteTypeInfo) -> bool {
        <i64 as Type<Sqlite>>::compatible(ty)
    }
}

impl<'q> Encode<'q, Sqlite> for Millis {
    fn encode_by_ref(
        &self,
        buf: &mut <Sqlite as sqlx::Database>::ArgumentBuffer<'q>,
    ) -> Result<IsNull, BoxDynError> {
        <i64 as Encode<'q, Sqlite>>::encode_by_ref(&self.0, buf)
    }
}

impl<'r> Decode<'r, Sqlite> for Millis {
    fn decode(value: SqliteValueRef<'r>) -> Result<Self, BoxDynError> {
        Ok(Millis(<i64 as Decode<'r, Sqlite>>::decode(value)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_saturate_instead_of_wrapping() {
        assert_eq!(Millis::MAX + Millis::new(1), Millis::MAX);
        assert_eq!(
            Millis::new(i64::MIN) - Millis::new(1),
            Millis::new(i64::MIN)
        );
        assert_eq!(Millis::from_secs(i64::MAX), Millis::MAX);
        assert_eq!(Millis::from_duration(Duration::MAX), Millis::MAX);
        assert_eq!(Millis::new(-5).as_duration(), Duration::ZERO);
        assert_eq!(Millis::from_secs(3).as_secs_f64(), 3.0);
        assert_eq!(
            Millis::new(1_500).as_duration(),
            Duration::from_millis(1_500)
        );
    }
}
