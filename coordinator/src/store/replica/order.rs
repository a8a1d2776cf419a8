//! The order of the journal's records. A record's rows are read by whoever holds the one
//! writing connection when its commits are done — the group writer inside its own
//! transaction, or a flush after any other write — and appended by whoever holds the
//! tail next, so two records can reach the tail in either order. A **ticket**, taken
//! while the connection is still held, is the commit order: records are appended in
//! ticket order, each waiting here until every ticket before it is appended or covered
//! by a snapshot (whose ticket is taken on the connection too, so that it holds every
//! commit of a smaller ticket). The records that are ready when a flush comes to the
//! tail go out in one write and one fsync: group commit of the journal's fsyncs, while
//! the writer runs its next group.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use tokio::sync::oneshot;

use super::journal::TableChanges;
use crate::error::{CoordError, CoordResult};

/// How a ticket's record ended: durable in the folder, or not (the message says why).
pub(super) type Outcome = Result<(), String>;

/// A queued record: its rows (`None`: nothing to append, such as a commit that failed
/// after its ticket was taken) and its waiter.
pub(super) struct Entry {
    pub(super) tables: Option<Vec<TableChanges>>,
    done: oneshot::Sender<Outcome>,
}

impl Entry {
    /// Tells the waiter, if it still waits.
    pub(super) fn finish(self, outcome: Outcome) {
        let _ = self.done.send(outcome);
    }
}

#[derive(Default)]
struct Queue {
    entries: BTreeMap<u64, Entry>,
    /// The smallest ticket not yet appended, covered or failed.
    next: u64,
    /// The newest snapshot's ticket: every smaller ticket's commits are in it.
    floor: u64,
}

/// The tickets and the records waiting for their turn.
pub(super) struct Order {
    issued: AtomicU64,
    queue: Mutex<Queue>,
}

impl std::fmt::Debug for Order {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Order")
            .field("issued", &self.issued.load(Ordering::SeqCst))
            .finish_non_exhaustive()
    }
}

impl Default for Order {
    fn default() -> Self {
        Self {
            issued: AtomicU64::new(0),
            queue: Mutex::new(Queue {
                next: 1,
                ..Queue::default()
            }),
        }
    }
}

fn lock(queue: &Mutex<Queue>) -> std::sync::MutexGuard<'_, Queue> {
    // A panic elsewhere while holding it leaves plain data behind: still usable.
    queue
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Order {
    /// The next ticket: to be taken only while the writing connection is held, after the
    /// notes it covers were read (or, for a snapshot, cleared).
    pub(super) fn ticket(&self) -> u64 {
        self.issued.fetch_add(1, Ordering::SeqCst) + 1
    }

    /// Queues a ticket's record; the receiver learns how it ended. A ticket the queue has
    /// gone past was covered by a snapshot (its commits are in it) or failed with the
    /// records around it.
    pub(super) fn queue(
        &self,
        ticket: u64,
        tables: Option<Vec<TableChanges>>,
    ) -> oneshot::Receiver<Outcome> {
        let (done, receiver) = oneshot::channel();
        let mut q = lock(&self.queue);
        let entry = Entry { tables, done };
        if ticket < q.next {
            let outcome = if ticket < q.floor {
                Ok(())
            } else {
                Err("the replica write that held it failed".to_string())
            };
            entry.finish(outcome);
        } else {
            q.entries.insert(ticket, entry);
        }
        receiver
    }

    /// Takes the run of queued records that are next in order, for one append.
    pub(super) fn take_ready(&self) -> Vec<Entry> {
        let mut q = lock(&self.queue);
        let mut ready = Vec::new();
        loop {
            let next = q.next;
            let Some(entry) = q.entries.remove(&next) else {
                break;
            };
            ready.push(entry);
            q.next += 1;
        }
        ready
    }

    /// A snapshot taken with `ticket` holds every commit of a smaller ticket: their
    /// records are durable without being appended.
    pub(super) fn covered(&self, ticket: u64) {
        let mut q = lock(&self.queue);
        q.floor = q.floor.max(ticket);
        let kept = q.entries.split_off(&ticket);
        for (_, entry) in std::mem::replace(&mut q.entries, kept) {
            entry.finish(Ok(()));
        }
        q.next = q.next.max(ticket + 1);
    }

    /// A write failed and the notes it carried are gone: every record issued so far and
    /// not yet durable fails with it (their commits wait for the next snapshot to be
    /// durable, and their callers are told to retry).
    pub(super) fn fail_all(&self, why: &str) {
        let mut q = lock(&self.queue);
        let issued = self.issued.load(Ordering::SeqCst);
        let kept = q.entries.split_off(&(issued + 1));
        for (_, entry) in std::mem::replace(&mut q.entries, kept) {
            entry.finish(Err(why.to_string()));
        }
        q.next = q.next.max(issued + 1);
    }
}

/// Waits for a queued record's outcome.
pub(super) async fn outcome(receiver: oneshot::Receiver<Outcome>) -> CoordResult<()> {
    match receiver.await {
        Ok(Ok(())) => Ok(()),
        Ok(Err(why)) => Err(CoordError::Replica(why)),
        Err(_) => Err(CoordError::Internal(
            "the replica dropped a record unwritten".into(),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn got(r: &mut oneshot::Receiver<Outcome>) -> Option<Outcome> {
        r.try_recv().ok()
    }

    #[test]
    fn records_go_out_in_ticket_order_whatever_order_they_are_queued_in() {
        let order = Order::default();
        let (a, b, c) = (order.ticket(), order.ticket(), order.ticket());
        let _rc = order.queue(c, None);
        assert!(order.take_ready().is_empty(), "c waits for a and b");
        let _rb = order.queue(b, None);
        assert!(order.take_ready().is_empty(), "b and c wait for a");
        let _ra = order.queue(a, None);
        assert_eq!(order.take_ready().len(), 3);
        assert!(order.take_ready().is_empty());
    }

    #[test]
    fn a_snapshot_covers_every_smaller_ticket_queued_or_late() {
        let order = Order::default();
        let (a, b) = (order.ticket(), order.ticket());
        let snap = order.ticket();
        let c = order.ticket();
        let mut rb = order.queue(b, None);
        let mut rc = order.queue(c, None);
        order.covered(snap);
        assert_eq!(got(&mut rb), Some(Ok(())));
        let mut ra = order.queue(a, None);
        assert_eq!(got(&mut ra), Some(Ok(())), "late, but in the snapshot");
        assert_eq!(got(&mut rc), None, "after the snapshot: still to append");
        let ready = order.take_ready();
        assert_eq!(ready.len(), 1);
        for e in ready {
            e.finish(Ok(()));
        }
        assert_eq!(got(&mut rc), Some(Ok(())));
    }

    #[test]
    fn a_failure_fails_everything_issued_and_not_durable_until_a_snapshot() {
        let order = Order::default();
        let (a, b) = (order.ticket(), order.ticket());
        let mut rb = order.queue(b, None);
        order.fail_all("disk full");
        assert_eq!(got(&mut rb), Some(Err("disk full".into())));
        let mut ra = order.queue(a, None);
        assert!(matches!(got(&mut ra), Some(Err(_))), "late, and failed");
        let c = order.ticket();
        let mut rc = order.queue(c, None);
        assert_eq!(got(&mut rc), None, "issued after the failure: waits");
        let snap = order.ticket();
        order.covered(snap);
        assert_eq!(got(&mut rc), Some(Ok(())));
    }
}
