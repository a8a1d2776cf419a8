//! Checkpointing the write-ahead log off the writer's path. SQLite's automatic checkpoint
//! runs inside the committing transaction — and with `synchronous = NORMAL` it is the one
//! step that waits for `fsync`, so every thousand pages one unlucky request paid ~10 ms.
//! The writer's connection therefore has automatic checkpoints turned off, and this task,
//! on a connection of its own, runs a passive checkpoint (which never blocks the writer)
//! a few times a second.
//!
//! The task is stopped, and its connection closed, before the store's final truncating
//! checkpoint ([`Checkpointer::stop`]): SQLite lets one checkpoint run at a time and
//! answers a second with "busy" at once, without waiting, so a passive checkpoint still
//! running at close left the log behind (seen once in CI, in `coordctl bench`).

use std::sync::Arc;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use sqlx::{ConnectOptions, Connection};
use tokio::sync::{watch, Mutex};
use tokio::task::JoinHandle;

use super::space::Space;

/// How often the log is checkpointed.
const EVERY: Duration = Duration::from_millis(250);

/// The running checkpointer of one store.
#[derive(Debug)]
pub(super) struct Checkpointer {
    stop: watch::Sender<bool>,
    task: Mutex<Option<JoinHandle<()>>>,
}

impl Checkpointer {
    /// Ends the task and waits until its connection is closed; later calls return at once.
    pub(super) async fn stop(&self) {
        let _ = self.stop.send(true);
        if let Some(task) = self.task.lock().await.take() {
            let _ = task.await;
        }
    }
}

/// Starts the checkpointer for the database of `pool`; it stops when the pool is closed
/// or [`Checkpointer::stop`] is called. It also measures the free space under the
/// database at each tick ([`Space`]).
pub(super) async fn spawn(
    opts: SqliteConnectOptions,
    pool: SqlitePool,
    space: Arc<Space>,
) -> sqlx::Result<Checkpointer> {
    let mut conn = opts.connect().await?;
    let (stop, mut stopped) = watch::channel(false);
    let task = tokio::spawn(async move {
        let mut tick = tokio::time::interval(EVERY);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = stopped.wait_for(|s| *s) => break,
            }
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
    Ok(Checkpointer {
        stop,
        task: Mutex::new(Some(task)),
    })
}
