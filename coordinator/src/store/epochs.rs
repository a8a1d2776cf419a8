//! Coordinator epochs (issue 30, migration 0013). A coordinator over a replica begins an
//! epoch when it starts; one restored on another node begins the next. A lease records
//! the epoch that granted it (`granted_epoch`) and the newest that acted on it
//! (`epoch`): a lease of an earlier epoch is acted on only once this epoch has adopted
//! it, and it is adopted only in the transaction that fenced it in (its job's current
//! lease, live, its worker's, unexpired), so a worker's running job goes on while a
//! lease that is no longer its worker's is refused as before. A result records the
//! epoch that stored it, which equals its lease's epoch: the history checker proves no
//! result was taken on a lease this epoch had not adopted.

use sqlx::{Sqlite, Transaction};

use super::acquire::json;
use super::{Reader, Store};
use crate::error::CoordResult;
use crate::ids::LeaseId;
use crate::millis::Millis;

/// The newest epoch begun on this database (0: none, no replica was ever used).
const CURRENT: &str = "(SELECT COALESCE(MAX(epoch), 0) FROM epochs)";

/// Adopts the fenced-in `leases` into the current epoch; logs each adopted.
pub(super) async fn adopt(tx: &mut Transaction<'_, Sqlite>, leases: &[LeaseId]) -> CoordResult<()> {
    let adopted: Vec<(LeaseId, i64)> = sqlx::query_as(&format!(
        "UPDATE leases SET epoch = {CURRENT} WHERE id IN (SELECT value FROM json_each(?)) \
         AND epoch < {CURRENT} RETURNING id, epoch"
    ))
    .bind(json(leases))
    .fetch_all(&mut **tx)
    .await?;
    for (lease, epoch) in adopted {
        tracing::debug!(target: goodbody_proto::HISTORY, lease = lease.get(), epoch, "adopted");
    }
    Ok(())
}

/// An epoch as the database records it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Epoch {
    /// Its number (1 for the first coordinator over a replica).
    pub epoch: i64,
    /// The replica it belongs to.
    pub replica_id: String,
}

impl Reader {
    /// The newest epoch begun on this database, if any.
    pub async fn newest_epoch(&self) -> CoordResult<Option<Epoch>> {
        let row: Option<(i64, String)> =
            sqlx::query_as("SELECT epoch, replica_id FROM epochs ORDER BY epoch DESC LIMIT 1")
                .fetch_optional(&self.pool)
                .await?;
        Ok(row.map(|(epoch, replica_id)| Epoch { epoch, replica_id }))
    }
}

impl Store {
    /// Begins the next epoch, after the newest in the database and after `floor` (the
    /// replica manifest's), and returns it.
    pub(super) async fn begin_epoch(
        &self,
        replica_id: &str,
        restored: bool,
        floor: i64,
        now: Millis,
    ) -> CoordResult<i64> {
        let host = goodbody_proto::provenance::host_name();
        Ok(sqlx::query_scalar(&format!(
            "INSERT INTO epochs (epoch, replica_id, host, pid, restored, started_ms) \
             VALUES (MAX({CURRENT}, ?) + 1, ?, ?, ?, ?, ?) RETURNING epoch"
        ))
        .bind(floor)
        .bind(replica_id)
        .bind(host)
        .bind(i64::from(std::process::id()))
        .bind(restored)
        .bind(now)
        .fetch_one(&self.pool)
        .await?)
    }
}
