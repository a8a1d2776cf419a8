//! The states of jobs and leases, as the `state` columns of `jobs` and `leases` spell
//! them (their `CHECK` constraints in migration 0001 list the same names; a test checks
//! both lists agree). Rust code compares and binds these types, never string literals;
//! SQL text still names a state literally where a partial index's `WHERE` must match
//! the query's for SQLite to use it.

use sqlx::encode::IsNull;
use sqlx::error::BoxDynError;
use sqlx::sqlite::{Sqlite, SqliteTypeInfo, SqliteValueRef};
use sqlx::{Decode, Encode, Type};

macro_rules! define_state_type {
    ($(#[$doc:meta])* $name:ident { $($(#[$vdoc:meta])* $variant:ident = $text:literal,)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vdoc])* $variant,)*
        }

        impl $name {
            /// Every state, in the order of the lifecycle.
            pub const ALL: &'static [$name] = &[$($name::$variant,)*];

            /// The state's name, as the database spells it.
            pub fn name(self) -> &'static str {
                match self {
                    $($name::$variant => $text,)*
                }
            }

            /// The state named `s`.
            pub fn parse(s: &str) -> Option<Self> {
                Self::ALL.iter().copied().find(|v| v.name() == s)
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl Type<Sqlite> for $name {
            fn type_info() -> SqliteTypeInfo {
                <&str as Type<Sqlite>>::type_info()
            }
            fn compatible(ty: &SqliteTypeInfo) -> bool {
                <&str as Type<Sqlite>>::compatible(ty)
            }
        }

        impl<'q> Encode<'q, Sqlite> for $name {
            fn encode_by_ref(
                &self,
                buf: &mut <Sqlite as sqlx::Database>::ArgumentBuffer<'q>,
            ) -> Result<IsNull, BoxDynError> {
                <&str as Encode<'q, Sqlite>>::encode_by_ref(&self.name(), buf)
            }
        }

        impl<'r> Decode<'r, Sqlite> for $name {
            fn decode(value: SqliteValueRef<'r>) -> Result<Self, BoxDynError> {
                let text = <&str as Decode<'r, Sqlite>>::decode(value)?;
                Self::parse(text).ok_or_else(|| {
                    format!(concat!("unknown ", stringify!($name), " '{}'"), text).into()
                })
            }
        }
    };
}

define_state_type!(
    /// Where a job is in its life.
    JobStatus {
        /// Waiting for a lease (perhaps not before a backoff's end).
        Pending = "pending",
        /// Held by a live lease.
        Leased = "leased",
        /// Its result is stored.
        Done = "done",
        /// Out of attempts (or of allowed losses, time limits or OOMs).
        Failed = "failed",
        /// Cancelled by `coordctl cancel`.
        Cancelled = "cancelled",
    }
);

define_state_type!(
    /// How a lease stands or how it ended.
    LeaseStatus {
        /// Granted and not ended: the only state a worker may act through.
        Live = "live",
        /// Its result was stored.
        Done = "done",
        /// Reaped after its expiry.
        Expired = "expired",
        /// Handed back by its worker (preempted, shutting down).
        Released = "released",
        /// Ended by an error its worker reported.
        Failed = "failed",
        /// Ended by the coordinator (the job was cancelled or resubmitted).
        Revoked = "revoked",
    }
);

#[cfg(test)]
mod tests {
    use super::*;

    /// The names a `CHECK (state IN (...))` of `table` in the schema allows.
    fn allowed(table: &str) -> Vec<String> {
        let schema = include_str!("../migrations/0001_init.sql");
        let start = schema
            .find(&format!("CREATE TABLE {table}"))
            .expect("the table");
        let check = &schema[start..];
        let list = &check[check.find("CHECK (state IN (").expect("its state check") + 17..];
        list[..list.find(')').unwrap()]
            .split(',')
            .map(|s| s.trim().trim_matches('\'').to_string())
            .collect()
    }

    #[test]
    fn the_states_are_the_ones_the_schema_allows_and_parse_back() {
        let names = |all: &[&'static str]| all.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let jobs: Vec<&str> = JobStatus::ALL.iter().map(|s| s.name()).collect();
        let leases: Vec<&str> = LeaseStatus::ALL.iter().map(|s| s.name()).collect();
        assert_eq!(names(&jobs), allowed("jobs"));
        assert_eq!(names(&leases), allowed("leases"));
        for s in JobStatus::ALL {
            assert_eq!(JobStatus::parse(s.name()), Some(*s));
        }
        for s in LeaseStatus::ALL {
            assert_eq!(LeaseStatus::parse(s.name()), Some(*s));
        }
        assert_eq!(JobStatus::parse("live"), None);
    }
}
