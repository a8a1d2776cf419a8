//! What a database says of where its results came from: the campaigns submitted to it
//! (with the file each was submitted from) and when its results were stored, for the
//! provenance a report records.

use super::Reader;
use crate::error::CoordResult;
use crate::records::CampaignRecord;

impl Reader {
    /// Every campaign submitted to this database, in submission order.
    pub async fn campaigns(&self) -> CoordResult<Vec<CampaignRecord>> {
        let rows: Vec<(String, i64, String, i64)> =
            sqlx::query_as("SELECT name, seed, source, created_ms FROM campaigns ORDER BY id")
                .fetch_all(&self.pool)
                .await?;
        Ok(rows
            .into_iter()
            .map(|(name, seed, source, created_ms)| CampaignRecord {
                name,
                seed: seed as u64,
                source,
                created_ms,
            })
            .collect())
    }

    /// When the first and the last stored result were stored (ms since the epoch);
    /// `None` without results. Two ends of the results' time index.
    pub async fn result_span(&self) -> CoordResult<Option<(i64, i64)>> {
        let (first, last): (Option<i64>, Option<i64>) =
            sqlx::query_as("SELECT MIN(created_ms), MAX(created_ms) FROM results")
                .fetch_one(&self.pool)
                .await?;
        Ok(first.zip(last))
    }
}
