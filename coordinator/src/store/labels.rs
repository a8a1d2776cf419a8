//! The labels jobs are counted under (`status --by phase|method|design`), kept as columns
//! of `jobs` so that counting never parses a spec. Common owns what the labels are
//! (`JobSpec::labels`); this module only stores them: at submission (`submit.rs`), and
//! once for the jobs stored before a label had its column (migration 0012, which calls
//! [`backfill`] inside its transaction).

use goodbody_common::job::{JobLabels, JobSpec};
use sqlx::{Row, Sqlite, Transaction};

use crate::error::{CoordError, CoordResult};

/// Jobs relabelled per statement (one JSON array of `[id, method, design]` each).
const CHUNK: usize = 10_000;

/// The design column's value: the index, or NULL for a job without a fixed body.
pub(super) fn design_column(labels: &JobLabels) -> Option<i64> {
    labels.design.map(|d| d as i64)
}

/// Sets `method` and `design` of every stored job from its spec, in the migration's
/// transaction. A spec this build cannot read (none should exist: older forms are read
/// by common's `stored` module) leaves that job's labels as the earlier migrations set
/// them, with a warning naming it.
pub(super) async fn backfill(tx: &mut Transaction<'_, Sqlite>) -> CoordResult<()> {
    let rows = sqlx::query("SELECT id, key, spec FROM jobs ORDER BY id")
        .fetch_all(&mut **tx)
        .await?;
    let mut labelled = Vec::with_capacity(rows.len());
    for r in &rows {
        let spec: &str = r.get("spec");
        match serde_json::from_str::<JobSpec>(spec) {
            Ok(spec) => {
                let labels = spec.labels();
                labelled.push(serde_json::json!([
                    r.get::<i64, _>("id"),
                    labels.method,
                    design_column(&labels)
                ]));
            }
            Err(e) => tracing::warn!(
                job = r.get::<&str, _>("key"),
                "the stored spec is unreadable ({e}); its job keeps the labels it had"
            ),
        }
    }
    for chunk in labelled.chunks(CHUNK) {
        let array =
            serde_json::to_string(chunk).map_err(|e| CoordError::Internal(e.to_string()))?;
        sqlx::query(
            "UPDATE jobs SET method = e.value ->> 1, design = e.value ->> 2
             FROM json_each(?) AS e WHERE jobs.id = e.value ->> 0",
        )
        .bind(array)
        .execute(&mut **tx)
        .await?;
    }
    Ok(())
}
