//! Group commit. The hot-path requests of every worker — acquire and complete — go to one
//! writer task, which takes all requests waiting in its queue, executes them together in
//! one transaction (one walk of the pending jobs, one INSERT of leases, one INSERT of
//! results ...) and then answers each. Under load one transaction serves dozens of
//! requests; a request arriving alone runs at once, it never waits for company.
//!
//! A group is all-or-nothing only as a transaction: should it fail as a whole (an SQL
//! error), its requests are retried one by one in their own transactions, so one bad
//! request cannot take its neighbours down with it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use sqlx::SqlitePool;
use tokio::sync::{mpsc, oneshot, watch};

use super::acquire::{acquire_group, AcquireRequest};
use super::complete::{complete_group, CompleteItem};
use super::replica::{Notes, Replica};
use crate::error::{CoordError, CoordResult};
use crate::records::Lease;

/// Most leases plus results one group may carry.
const MAX_GROUP_ITEMS: usize = 8192;
/// Requests that may wait for the writer before senders are held back.
const QUEUE: usize = 4096;

/// A request for the writer.
#[derive(Debug)]
pub(super) enum Request {
    /// Grant leases.
    Acquire(AcquireRequest),
    /// Store results.
    Complete(Vec<CompleteItem>),
}

impl Request {
    fn weight(&self) -> usize {
        match self {
            Request::Acquire(a) => a.max as usize,
            Request::Complete(items) => items.len(),
        }
    }
}

/// The writer's answer to one request.
#[derive(Debug)]
pub(super) enum Answer {
    /// Leases granted.
    Acquire(CoordResult<Vec<Lease>>),
    /// One answer per result.
    Complete(Vec<CoordResult<bool>>),
}

/// A request with the way back to its caller.
#[derive(Debug)]
pub(super) struct Op {
    request: Request,
    reply: oneshot::Sender<CoordResult<Answer>>,
}

/// Counts of the writer's work since the store was opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GroupStats {
    /// Transactions the writer ran for groups.
    pub groups: u64,
    /// Requests those groups carried.
    pub requests: u64,
    /// Groups that failed as a whole and had their requests retried one by one.
    pub retried_alone: u64,
}

#[derive(Debug, Default)]
struct Counters {
    groups: AtomicU64,
    requests: AtomicU64,
    retried_alone: AtomicU64,
}

/// The sending side of the writer task.
#[derive(Debug, Clone)]
pub(super) struct GroupWriter {
    tx: mpsc::Sender<Op>,
    counters: Arc<Counters>,
}

impl GroupWriter {
    /// Starts the writer task on the current runtime; it ends when the last sender is
    /// dropped. After each commit that stored a result it bumps `stored`.
    pub(super) fn spawn(
        pool: SqlitePool,
        stored: Arc<watch::Sender<u64>>,
        replica: Option<Arc<Replica>>,
    ) -> Self {
        let (tx, rx) = mpsc::channel(QUEUE);
        let counters = Arc::new(Counters::default());
        tokio::spawn(run(pool, rx, counters.clone(), stored, replica));
        Self { tx, counters }
    }

    /// What the writer has done so far.
    pub(super) fn stats(&self) -> GroupStats {
        GroupStats {
            groups: self.counters.groups.load(Ordering::Relaxed),
            requests: self.counters.requests.load(Ordering::Relaxed),
            retried_alone: self.counters.retried_alone.load(Ordering::Relaxed),
        }
    }

    /// Queues a request and waits for its answer.
    pub(super) async fn call(&self, request: Request) -> CoordResult<Answer> {
        let (reply, answer) = oneshot::channel();
        self.tx
            .send(Op { request, reply })
            .await
            .map_err(|_| CoordError::Internal("the store's writer has stopped".into()))?;
        answer
            .await
            .map_err(|_| CoordError::Internal("the store's writer dropped a request".into()))?
    }
}

async fn run(
    pool: SqlitePool,
    mut rx: mpsc::Receiver<Op>,
    counters: Arc<Counters>,
    stored: Arc<watch::Sender<u64>>,
    replica: Option<Arc<Replica>>,
) {
    // With a replica, a group's answers wait until its commit is durable there: its
    // record (read inside its transaction) appended in turn, or a flush after it.
    let durable = |pool: SqlitePool,
                   replica: Option<Arc<Replica>>,
                   record: Option<(u64, Notes)>| async move {
        match (replica, record) {
            (Some(r), Some((ticket, notes))) => r.settle(ticket, notes, &pool).await,
            (Some(r), None) => r.flush(&pool).await,
            (None, _) => Ok(()),
        }
    };
    while let Some(first) = rx.recv().await {
        let mut size = first.request.weight();
        let mut ops = vec![first];
        while size < MAX_GROUP_ITEMS {
            match rx.try_recv() {
                Ok(op) => {
                    size += op.request.weight();
                    ops.push(op);
                }
                Err(_) => break,
            }
        }
        counters.groups.fetch_add(1, Ordering::Relaxed);
        counters
            .requests
            .fetch_add(ops.len() as u64, Ordering::Relaxed);
        let requests: Vec<&Request> = ops.iter().map(|o| &o.request).collect();
        let executed = execute(&pool, &requests, replica.as_deref()).await;
        match executed {
            // With a replica the answers go out once the commit is durable there, from a
            // task of their own: the writer runs the next group meanwhile, and the
            // records that are ready together share one write and one fsync.
            Ok((answers, record)) if replica.is_some() => {
                let (pool, replica, stored) = (pool.clone(), replica.clone(), stored.clone());
                tokio::spawn(async move {
                    match durable(pool, replica, record).await {
                        Ok(()) => {
                            if answers.iter().any(stores_a_result) {
                                stored.send_modify(|n| *n += 1);
                            }
                            for (op, answer) in ops.into_iter().zip(answers) {
                                let _ = op.reply.send(Ok(answer));
                            }
                        }
                        Err(e) => {
                            let msg = e.to_string();
                            for op in ops {
                                let _ = op.reply.send(Err(CoordError::Replica(msg.clone())));
                            }
                        }
                    }
                });
            }
            Ok((answers, _)) => {
                if answers.iter().any(stores_a_result) {
                    stored.send_modify(|n| *n += 1);
                }
                for (op, answer) in ops.into_iter().zip(answers) {
                    let _ = op.reply.send(Ok(answer));
                }
            }
            Err(e) if ops.len() == 1 => {
                let _ = ops.pop().expect("one op").reply.send(Err(e));
            }
            Err(e) => {
                tracing::warn!(
                    "a group of {} requests failed ({e}); retrying them one by one",
                    ops.len()
                );
                counters.retried_alone.fetch_add(1, Ordering::Relaxed);
                for op in ops {
                    let answer = match execute(&pool, &[&op.request], replica.as_deref()).await {
                        Ok((mut a, record)) => durable(pool.clone(), replica.clone(), record)
                            .await
                            .map(|()| a.pop().expect("one answer")),
                        Err(e) => Err(e),
                    };
                    if answer.as_ref().is_ok_and(stores_a_result) {
                        stored.send_modify(|n| *n += 1);
                    }
                    let _ = op.reply.send(answer);
                }
            }
        }
    }
}

/// Whether a committed answer stored a new result (`Ok(false)`: newly stored; a
/// duplicate is `Ok(true)`), which followers of the results are told of.
fn stores_a_result(answer: &Answer) -> bool {
    matches!(answer, Answer::Complete(c) if c.iter().any(|r| matches!(r, Ok(false))))
}

/// What a group's transaction read for the replica: its record's ticket and rows.
type Record = Option<(u64, Notes)>;

/// Executes `requests` in one transaction and returns their answers in order, and, with
/// a replica that is not behind, the transaction's changed rows read just before it
/// commits (so that the writer never waits behind itself for the connection).
async fn execute(
    pool: &SqlitePool,
    requests: &[&Request],
    replica: Option<&Replica>,
) -> CoordResult<(Vec<Answer>, Record)> {
    let mut tx = pool.begin().await?;
    let items: Vec<&CompleteItem> = requests
        .iter()
        .filter_map(|r| {
            if let Request::Complete(i) = r {
                Some(i.iter())
            } else {
                None
            }
        })
        .flatten()
        .collect();
    let acquires: Vec<AcquireRequest> = requests
        .iter()
        .filter_map(|r| {
            if let Request::Acquire(a) = r {
                Some(a.clone())
            } else {
                None
            }
        })
        .collect();
    // Results first, so that a group's results are stored even before its new leases.
    let mut stored = complete_group(&mut tx, &items).await?.into_iter();
    let mut granted = acquire_group(&mut tx, &acquires).await?.into_iter();
    let record = match replica {
        Some(r) if r.reads_inline() => Some(r.read_in(&mut tx).await?),
        _ => None,
    };
    if let Err(e) = tx.commit().await {
        if let (Some(r), Some((ticket, _))) = (replica, &record) {
            // The ticket goes by with no record, and the replica is behind: the notes
            // taken held earlier commits' rows too.
            r.abandon(*ticket, pool).await;
        }
        return Err(e.into());
    }
    let answers = requests
        .iter()
        .map(|r| match r {
            Request::Acquire(_) => Answer::Acquire(granted.next().expect("one answer per acquire")),
            Request::Complete(i) => Answer::Complete(stored.by_ref().take(i.len()).collect()),
        })
        .collect();
    Ok((answers, record))
}
