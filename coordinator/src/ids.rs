//! The ids of jobs, leases and workers as types of their own (HyperQueue's
//! `define_id_type!`), so that a lease id cannot be passed where a worker id is meant:
//! `put_checkpoint(worker, lease, …)` took interchangeable integers before.
//!
//! Each is a SQLite rowid (a positive `i64`) and binds to and decodes from its `INTEGER`
//! column directly, so the store needs no casts; the wire carries them as `u64`, and
//! [`TryFrom<u64>`] refuses one no row can have instead of wrapping it negative.

use serde::{Deserialize, Serialize};
use sqlx::encode::IsNull;
use sqlx::error::BoxDynError;
use sqlx::sqlite::{Sqlite, SqliteTypeInfo, SqliteValueRef};
use sqlx::{Decode, Encode, Type};

/// An id from the wire that no row can have (above `i64::MAX`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{kind} id {value} is out of range (ids are at most {max})", max = i64::MAX)]
pub struct IdOutOfRange {
    /// Which id.
    pub kind: &'static str,
    /// The value received.
    pub value: u64,
}

macro_rules! define_id_type {
    ($(#[$doc:meta])* $name:ident, $kind:literal) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name(i64);

        impl $name {
            /// The id as the wire carries it.
            pub fn get(self) -> u64 {
                self.0 as u64
            }
        }

        impl TryFrom<u64> for $name {
            type Error = IdOutOfRange;
            fn try_from(value: u64) -> Result<Self, IdOutOfRange> {
                i64::try_from(value)
                    .map($name)
                    .map_err(|_| IdOutOfRange { kind: $kind, value })
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.0.fmt(f)
            }
        }

        impl Type<Sqlite> for $name {
            fn type_info() -> SqliteTypeInfo {
                <i64 as Type<Sqlite>>::type_info()
            }
            fn compatible(ty: &SqliteTypeInfo) -> bool {
                <i64 as Type<Sqlite>>::compatible(ty)
            }
        }

        impl<'q> Encode<'q, Sqlite> for $name {
            fn encode_by_ref(
                &self,
                buf: &mut <Sqlite as sqlx::Database>::ArgumentBuffer<'q>,
            ) -> Result<IsNull, BoxDynError> {
                <i64 as Encode<'q, Sqlite>>::encode_by_ref(&self.0, buf)
            }
        }

        // Read by the bulk reader (`store::bulk`), which reads through rusqlite.
        impl rusqlite::types::FromSql for $name {
            fn column_result(
                value: rusqlite::types::ValueRef<'_>,
            ) -> rusqlite::types::FromSqlResult<Self> {
                i64::column_result(value).map($name)
            }
        }

        impl<'r> Decode<'r, Sqlite> for $name {
            fn decode(value: SqliteValueRef<'r>) -> Result<Self, BoxDynError> {
                Ok($name(<i64 as Decode<'r, Sqlite>>::decode(value)?))
            }
        }
    };
}

define_id_type!(
    /// A job: its row in `jobs`, numbered in the campaign's order.
    JobId,
    "job"
);
define_id_type!(
    /// A lease: one attempt at a job, its row in `leases`.
    LeaseId,
    "lease"
);
define_id_type!(
    /// A worker: its registration, its row in `workers`.
    WorkerId,
    "worker"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_id_no_row_can_have_is_refused_by_name() {
        assert_eq!(LeaseId::try_from(7).map(LeaseId::get), Ok(7));
        let e = JobId::try_from(u64::MAX).unwrap_err();
        assert_eq!(e.kind, "job");
        assert!(
            e.to_string()
                .contains("job id 18446744073709551615 is out of range"),
            "{e}"
        );
        assert!(WorkerId::try_from(1 << 63).is_err());
        assert!(WorkerId::try_from((1 << 63) - 1).is_ok());
    }
}
