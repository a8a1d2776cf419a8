//! Checkpointing the write-ahead log off the writer's path. SQLite's automatic checkpoint
//! runs inside the committing transaction — and with `synchronous = NORMAL` it is the one
//! step that waits for `fsync`, so every thousand pages one unlucky request paid ~10 ms.
//! The writer's connection therefore has automatic checkpoints turned off, and this task,
//! on a connection of its own, runs a passive checkpoint (which never blocks the writer)
//! a few times a second.

use std::sync::Arc;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use sqlx::{ConnectOptions, Connection};

use super::space::Space;

/// How often the log is checkpointed.
const EVERY: Duration = Duration::from_millis(250);

/// Starts the checkpointer for the database of `pool`; it stops when the pool is closed.
/// It also measures the free space under the database at each tick ([`Space`]).
pub(super) async fn spawn(
    opts: SqliteConnectOptions,
    pool: SqlitePool,
    space: Arc<Space>,
) -> sqlx::Result<()> {
    let mut conn = opts.connect().await?;
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(EVERY);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tick.tick().await;
            if pool.is_closed() {
                break;
            }
            space.refresh();
            if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(PASSIVE)")
                .execute(&mut conn)
                .await
            {
                tracing::warn!("WAL checkpoint failed (will retry): {e}");
            }
        }
        let _ = conn.close().await;
    });
    Ok(())
}
