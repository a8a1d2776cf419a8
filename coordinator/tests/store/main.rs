//! The store against a real SQLite file, with time given explicitly: one module per
//! path of `coordinator/src/store/`: acquiring (`acquire.rs`), leasing (`leases.rs`),
//! submitting (`submit.rs`), completing (`complete.rs`), group commit (`group.rs`),
//! opening (`mod.rs`), the diagnosis (`doctor.rs`) and replicating (`replica/`).

pub(crate) use goodbody_common::attempt::Reason;
pub(crate) use goodbody_coordinator::lease::LeasePolicy;
pub(crate) use goodbody_coordinator::records::{Completion, Provenance, WorkerRegistration};
pub(crate) use goodbody_coordinator::store::Store;

pub(crate) use goodbody_common::job::Phase;
pub(crate) use goodbody_coordinator::ids::{JobId, LeaseId, WorkerId};
pub(crate) use goodbody_coordinator::records::Lease;
pub(crate) use goodbody_test_support::{noop_campaign, rt, rt2, Scratch};

mod acquiring;
mod completing;
mod diagnosing;
mod grouping;
mod leasing;
mod opening;
mod replicating;
mod submitting;

/// A grant's ids as the store takes them (the wire's `Lease` carries them as `u64`).
pub(crate) trait Grant {
    fn lease(&self) -> LeaseId;
    fn job(&self) -> JobId;
}

impl Grant for Lease {
    fn lease(&self) -> LeaseId {
        id(self.lease_id)
    }
    fn job(&self) -> JobId {
        id(self.job_id)
    }
}

/// Registers a worker of one thread at time 0.
pub(crate) async fn worker(store: &Store) -> WorkerId {
    let registration = WorkerRegistration {
        threads: 1,
        ..Default::default()
    };
    store
        .register_worker(&registration, goodbody_coordinator::millis::Millis::new(0))
        .await
        .unwrap()
}

/// A noop job's result under `lease`.
pub(crate) fn noop(lease: LeaseId, output: &str, prov: &Provenance) -> Completion {
    Completion {
        lease_id: lease,
        phase: Phase::Noop,
        payload: output.to_string(),
        blob: Vec::new(),
        provenance: prov.clone(),
    }
}

pub(crate) fn id<T: TryFrom<u64>>(n: u64) -> T
where
    T::Error: std::fmt::Debug,
{
    T::try_from(n).unwrap()
}
