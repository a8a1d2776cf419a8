//! The worker's state and the events that change it, apart from all I/O (as tako's
//! worker reactor keeps its state apart from its transport): which jobs run under which
//! leases, what waits to be delivered (results, errors, checkpoints), which leases to
//! hand back, and whether the worker is draining. `session` feeds it events — a job
//! thread's report, a heartbeat's verdict, a stop — and carries out what it asks for
//! over the network, each on its own schedule.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::Ordering;
use std::sync::Arc;

use goodbody_common::attempt::Reason;
use tokio::time::Instant;

use crate::control::{Control, Event};
use crate::rpc::Provenance;

/// Why the worker stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitReason {
    /// Nothing left to do.
    Idle,
    /// A stop signal (SIGTERM/SIGINT or the embedding program).
    Stopped,
    /// `--max-runtime` elapsed.
    MaxRuntime,
}

/// Something to deliver to the coordinator, kept until it is accepted or refused for
/// good (so a result outlives a coordinator that is away).
#[derive(Debug, Clone, PartialEq)]
pub enum Outgoing {
    /// A finished job's result.
    Complete {
        /// Its lease.
        lease_id: u64,
        /// The output, JSON.
        result_json: String,
        /// Its binary side-car.
        blob: Vec<u8>,
        /// Who computed it (boxed: most of the variant's size).
        prov: Box<Provenance>,
    },
    /// A job's error.
    Fail {
        /// Its lease.
        lease_id: u64,
        /// `app_error` or `panic`.
        reason: Reason,
        /// What went wrong.
        error: String,
    },
}

struct Running {
    control: Arc<Control>,
    revoked: bool,
}

/// The worker's state between events.
#[derive(Default)]
pub struct Lifecycle {
    running: HashMap<u64, Running>,
    /// Results and errors to deliver, oldest first.
    outbox: VecDeque<Outgoing>,
    /// The latest checkpoint of each lease not yet stored, with its CPU seconds.
    checkpoints: HashMap<u64, (Vec<u8>, f64)>,
    /// Leases stopped on request, to hand back when the drain ends.
    to_release: Vec<u64>,
    draining: Option<(Instant, ExitReason)>,
}

impl Lifecycle {
    /// A job started under `lease_id`.
    pub fn started(&mut self, lease_id: u64, control: Arc<Control>) {
        self.running.insert(
            lease_id,
            Running {
                control,
                revoked: false,
            },
        );
    }

    /// A job thread's report. `prov` is the provenance a finished job's result carries
    /// (its CPU and wall times are filled in here). Returns true when a thread came free.
    pub fn on_job_event(&mut self, ev: Event, prov: &Provenance) -> bool {
        match ev {
            Event::Checkpoint {
                lease_id,
                data,
                cpu_seconds,
            } => {
                if self.running.get(&lease_id).is_some_and(|r| !r.revoked) {
                    self.checkpoints.insert(lease_id, (data, cpu_seconds));
                }
                false
            }
            Event::Stopped {
                lease_id,
                data,
                cpu_seconds,
            } => {
                if let Some(r) = self.running.remove(&lease_id) {
                    if r.revoked {
                        self.checkpoints.remove(&lease_id);
                    } else {
                        if !data.is_empty() {
                            self.checkpoints.insert(lease_id, (data, cpu_seconds));
                        }
                        self.to_release.push(lease_id);
                    }
                }
                true
            }
            Event::Finished {
                lease_id,
                result_json,
                blob,
                cpu_seconds,
                wall_seconds,
            } => {
                let revoked = self.running.remove(&lease_id).is_some_and(|r| r.revoked);
                self.checkpoints.remove(&lease_id);
                if !revoked {
                    let prov = Box::new(Provenance {
                        cpu_seconds,
                        wall_seconds,
                        ..prov.clone()
                    });
                    self.outbox.push_back(Outgoing::Complete {
                        lease_id,
                        result_json,
                        blob,
                        prov,
                    });
                }
                true
            }
            Event::Failed {
                lease_id,
                reason,
                error,
            } => {
                let revoked = self.running.remove(&lease_id).is_some_and(|r| r.revoked);
                self.checkpoints.remove(&lease_id);
                if !revoked {
                    tracing::warn!(lease = lease_id, %reason, %error, "job failed");
                    self.outbox.push_back(Outgoing::Fail {
                        lease_id,
                        reason,
                        error,
                    });
                }
                true
            }
        }
    }

    /// The coordinator says the lease is no longer this worker's (expired, replaced,
    /// cancelled, or already completed by an upload whose answer was lost): stop its
    /// job and deliver nothing of it, since fencing would refuse it.
    pub fn revoke(&mut self, lease_id: u64, why: &str) {
        tracing::debug!(target: goodbody_proto::HISTORY, lease = lease_id, "revoked");
        if let Some(r) = self.running.get_mut(&lease_id) {
            tracing::warn!(
                lease = lease_id,
                reason = why,
                "coordinator says stop this job"
            );
            r.revoked = true;
            r.control.request_stop();
        }
        self.checkpoints.remove(&lease_id);
        self.to_release.retain(|&l| l != lease_id);
        self.settle(lease_id);
    }

    /// Starts the drain: every job checkpoints and stops at its next step boundary.
    pub fn start_drain(&mut self, now: Instant, reason: ExitReason) {
        if self.draining.is_none() {
            self.draining = Some((now, reason));
            for r in self.running.values() {
                r.control.request_stop();
            }
        }
    }

    /// The drain's start and reason, while draining.
    pub fn draining(&self) -> Option<(Instant, ExitReason)> {
        self.draining
    }

    /// Whether nothing is left to do before exiting: no job runs, nothing waits.
    pub fn settled(&self) -> bool {
        self.running.is_empty() && self.checkpoints.is_empty() && self.outbox.is_empty()
    }

    /// Asks every running job for a checkpoint at its next step boundary.
    pub fn request_checkpoints(&self) {
        for r in self.running.values() {
            r.control.checkpoint.store(true, Ordering::Relaxed);
        }
    }

    /// The leases heartbeats extend: those of running jobs and those whose result or
    /// error waits to be delivered, so that an upload slower than the lease TTL does not
    /// lose the work it carries.
    pub fn lease_ids(&self) -> Vec<u64> {
        let running = self
            .running
            .iter()
            .filter(|(_, r)| !r.revoked)
            .map(|(&l, _)| l);
        let waiting = self.outbox.iter().map(|m| match m {
            Outgoing::Complete { lease_id, .. } | Outgoing::Fail { lease_id, .. } => *lease_id,
        });
        let mut ids: Vec<u64> = running.chain(waiting).collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// Jobs running now.
    pub fn running(&self) -> usize {
        self.running.len()
    }

    /// Up to `max` results to deliver in one request.
    pub fn completions(&self, max: usize) -> Vec<(u64, String, Vec<u8>, Provenance)> {
        self.outbox
            .iter()
            .filter_map(|m| match m {
                Outgoing::Complete {
                    lease_id,
                    result_json,
                    blob,
                    prov,
                } => Some((
                    *lease_id,
                    result_json.clone(),
                    blob.clone(),
                    (**prov).clone(),
                )),
                Outgoing::Fail { .. } => None,
            })
            .take(max)
            .collect()
    }

    /// Whether a result, an error or a checkpoint waits to be delivered.
    pub fn has_undelivered(&self) -> bool {
        !self.outbox.is_empty() || !self.checkpoints.is_empty()
    }

    /// Whether a result or an error waits to be delivered.
    pub fn has_outgoing(&self) -> bool {
        !self.outbox.is_empty()
    }

    /// A job that could not even start: its error, to deliver.
    pub fn failed_to_start(&mut self, lease_id: u64, error: String) {
        self.outbox.push_back(Outgoing::Fail {
            lease_id,
            reason: Reason::AppError,
            error,
        });
    }

    /// The errors waiting to be delivered, oldest first.
    pub fn failures(&self) -> Vec<(u64, Reason, String)> {
        self.outbox
            .iter()
            .filter_map(|m| match m {
                Outgoing::Fail {
                    lease_id,
                    reason,
                    error,
                } => Some((*lease_id, *reason, error.clone())),
                Outgoing::Complete { .. } => None,
            })
            .collect()
    }

    /// The checkpoints waiting to be stored: lease, data and CPU seconds.
    pub fn unstored_checkpoints(&self) -> Vec<(u64, Vec<u8>, f64)> {
        self.checkpoints
            .iter()
            .map(|(&l, (data, cpu))| (l, data.clone(), *cpu))
            .collect()
    }

    /// A checkpoint the coordinator stored.
    pub fn checkpoint_stored(&mut self, lease_id: u64) {
        self.checkpoints.remove(&lease_id);
    }

    /// The leases stopped on request, taken to be handed back.
    pub fn take_to_release(&mut self) -> Vec<u64> {
        std::mem::take(&mut self.to_release)
    }

    /// A delivered (or finally refused) result or error leaves the outbox.
    pub fn settle(&mut self, lease_id: u64) {
        self.outbox.retain(|m| !matches!(m, Outgoing::Complete { lease_id: l, .. } | Outgoing::Fail { lease_id: l, .. } if *l == lease_id));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finished(lease_id: u64) -> Event {
        Event::Finished {
            lease_id,
            result_json: "{}".into(),
            blob: vec![],
            cpu_seconds: 1.5,
            wall_seconds: 2.0,
        }
    }

    #[test]
    fn a_finished_job_waits_in_the_outbox_with_its_times_until_settled() {
        let mut l = Lifecycle::default();
        l.started(7, Arc::default());
        assert_eq!(l.lease_ids(), vec![7]);
        let prov = Provenance {
            host: "h".into(),
            ..Default::default()
        };
        assert!(l.on_job_event(finished(7), &prov));
        let batch = l.completions(256);
        assert_eq!(batch.len(), 1);
        assert_eq!(
            (
                batch[0].3.host.as_str(),
                batch[0].3.cpu_seconds,
                batch[0].3.wall_seconds
            ),
            ("h", 1.5, 2.0)
        );
        assert!(!l.settled());
        assert_eq!(
            l.lease_ids(),
            vec![7],
            "a waiting result's lease is still heartbeated"
        );
        l.settle(7);
        assert!(l.settled());
        assert!(l.lease_ids().is_empty());
    }

    #[test]
    fn a_revoked_lease_drops_its_waiting_result() {
        let mut l = Lifecycle::default();
        l.started(4, Arc::default());
        l.on_job_event(finished(4), &Provenance::default());
        l.revoke(4, "expired");
        assert!(l.completions(256).is_empty() && l.lease_ids().is_empty() && l.settled());
    }

    #[test]
    fn a_revoked_lease_delivers_nothing_and_is_not_released() {
        let mut l = Lifecycle::default();
        let control = Arc::new(Control::default());
        l.started(3, control.clone());
        l.on_job_event(
            Event::Checkpoint {
                lease_id: 3,
                data: vec![1],
                cpu_seconds: 0.1,
            },
            &Provenance::default(),
        );
        l.revoke(3, "expired");
        assert!(
            control.stop.load(Ordering::Relaxed),
            "the job is told to stop"
        );
        assert!(l.lease_ids().is_empty(), "no more heartbeats for it");
        assert!(l.checkpoints.is_empty());
        l.on_job_event(
            Event::Stopped {
                lease_id: 3,
                data: vec![2],
                cpu_seconds: 0.2,
            },
            &Provenance::default(),
        );
        assert!(l.to_release.is_empty() && l.checkpoints.is_empty() && l.settled());
    }

    #[test]
    fn a_drain_stops_every_job_and_releases_them_with_their_checkpoints() {
        let mut l = Lifecycle::default();
        let (a, b) = (Arc::new(Control::default()), Arc::new(Control::default()));
        l.started(1, a.clone());
        l.started(2, b.clone());
        l.start_drain(Instant::now(), ExitReason::Stopped);
        assert!(a.stop.load(Ordering::Relaxed) && b.stop.load(Ordering::Relaxed));
        l.on_job_event(
            Event::Stopped {
                lease_id: 1,
                data: vec![9],
                cpu_seconds: 0.5,
            },
            &Provenance::default(),
        );
        l.on_job_event(finished(2), &Provenance::default());
        assert_eq!(l.to_release, vec![1]);
        assert_eq!(l.checkpoints.get(&1).map(|c| c.0.clone()), Some(vec![9]));
        assert_eq!(l.running(), 0);
        assert!(
            !l.settled(),
            "the checkpoint and the result still wait to be delivered"
        );
    }
}
