//! The history checker of the fault tests (Jepsen's way: run a workload through faults,
//! record what happened on both sides, then prove invariants over the record).
//!
//! The record: the coordinator's and the workers' `goodbody::history` log events (debug
//! level, asked for with `GOODBODY_LOG=info,goodbody::history=debug`) — leases granted
//! with the checkpoint they carry, results stored, repeated or fenced, checkpoints stored
//! (coordinator, each logged before its request is answered); leases taken with the
//! checkpoint they resume from, results accepted or refused, checkpoints acknowledged,
//! leases the coordinator said were no longer theirs (workers) — and the campaign
//! database. The invariants:
//! 1. every job is done exactly once: one result per job, one `stored` per job (or, for a
//!    result made durable by a coordinator killed before it answered, none, and its
//!    worker's repeat answered as a duplicate, or the worker told the lease is settled);
//! 2. no result is accepted from a lease that was not current: each job's result is from
//!    its newest lease, and nothing was stored from any other;
//! 3. no acknowledged result is lost: every result a worker saw accepted is the stored one;
//! 4. every job resumed from its newest acknowledged checkpoint: each lease a worker took
//!    resumed from exactly the checkpoint the coordinator had stored last for that job
//!    before granting it (and sent with it).
//!
//! Final exports equal to an undisturbed run are checked by each test itself.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// One history event: its name and fields.
#[derive(Debug, Clone)]
pub struct Event {
    /// `granted`, `stored`, `duplicate`, `fenced`, `checkpoint` (coordinator);
    /// `leased`, `accepted`, `refused`, `checkpointed`, `revoked` (workers).
    pub name: String,
    /// Its fields (`lease`, `job`, `resumed_from`, `hash`, ...).
    pub fields: HashMap<String, String>,
}

impl Event {
    fn u64(&self, k: &str) -> u64 {
        self.fields
            .get(k)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("history event {self:?} has no {k}"))
    }
}

/// The history events of log files, in file order, files in the order given.
pub fn read(logs: &[PathBuf]) -> Vec<Event> {
    let mut out = Vec::new();
    for log in logs {
        let text =
            std::fs::read_to_string(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        for line in text.lines() {
            let Some((_, rest)) = line.split_once("goodbody::history: ") else {
                continue;
            };
            let mut words = rest.split_whitespace();
            let Some(name) = words.next() else { continue };
            let fields = words
                .filter_map(|w| w.split_once('='))
                .map(|(k, v)| (k.to_string(), v.trim_matches('"').to_string()))
                .collect();
            out.push(Event {
                name: name.to_string(),
                fields,
            });
        }
    }
    out
}

/// What the checker saw.
#[derive(Debug, Default)]
pub struct Checked {
    /// Leases granted.
    pub granted: usize,
    /// Results the coordinator refused by fencing.
    pub fenced: usize,
    /// Results repeated (the same lease's result again).
    pub duplicates: usize,
    /// Leases that resumed from a checkpoint.
    pub resumed: usize,
    /// Checkpoints acknowledged.
    pub checkpoints: usize,
    /// Results stored whose first answer their worker never heard (it never saw them
    /// accepted, or sent them again; or it died first).
    pub answers_lost: usize,
    /// Of those, the ones whose worker later learned the result was settled: it sent
    /// the result again (answered as a duplicate) or a heartbeat told it the lease was
    /// no longer its.
    pub answers_lost_then_learned: usize,
}

/// Proves the four invariants over a campaign's record; panics naming the first broken.
pub fn check(db: &Path, coordinator_logs: &[PathBuf], worker_logs: &[PathBuf]) -> Checked {
    use sqlx::Connection;
    // The database: jobs, their leases (id order is grant order), their results.
    let (jobs, lease_job, results) = crate::rt().block_on(async {
        let mut c = crate::read_only(db).await;
        let jobs: Vec<(i64, String)> = sqlx::query_as("SELECT id, state FROM jobs")
            .fetch_all(&mut c)
            .await
            .unwrap();
        let leases: Vec<(i64, i64)> = sqlx::query_as("SELECT id, job_id FROM leases ORDER BY id")
            .fetch_all(&mut c)
            .await
            .unwrap();
        let results: Vec<(i64, i64)> = sqlx::query_as("SELECT job_id, lease_id FROM results")
            .fetch_all(&mut c)
            .await
            .unwrap();
        c.close().await.unwrap();
        (
            jobs,
            leases
                .into_iter()
                .map(|(l, j)| (l as u64, j as u64))
                .collect::<BTreeMap<_, _>>(),
            results,
        )
    });
    let result_of: HashMap<u64, u64> = results
        .iter()
        .map(|(j, l)| (*j as u64, *l as u64))
        .collect();
    // 1. Every job done, exactly one result each.
    for (id, state) in &jobs {
        assert_eq!(state, "done", "invariant 1: job {id} is {state}, not done");
        assert!(
            result_of.contains_key(&(*id as u64)),
            "invariant 1: job {id} has no result"
        );
    }
    assert_eq!(results.len(), jobs.len(), "invariant 1: one result per job");
    let c = read(coordinator_logs);
    let w = read(worker_logs);
    assert!(
        c.iter().any(|e| e.name == "granted"),
        "the coordinator's history was recorded (GOODBODY_LOG with goodbody::history=debug)"
    );
    assert!(
        w.iter().any(|e| e.name == "leased"),
        "the workers' history was recorded"
    );
    let mut stored_per_job: HashMap<u64, usize> = HashMap::new();
    for e in c.iter().filter(|e| e.name == "stored") {
        let lease = e.u64("lease");
        let job = lease_job[&lease];
        *stored_per_job.entry(job).or_default() += 1;
        // 2. Stored only from the lease that is the job's result, and its newest.
        assert_eq!(
            result_of.get(&job),
            Some(&lease),
            "invariant 2: lease {lease} of job {job} was stored but is not its result"
        );
        let newest = lease_job
            .iter()
            .filter(|(_, j)| **j == job)
            .map(|(l, _)| *l)
            .max()
            .unwrap();
        assert_eq!(lease, newest, "invariant 2: job {job}'s result came from lease {lease}, not its newest lease {newest}");
    }
    // A result made durable whose answer never went out (its coordinator killed between
    // the commit, or the replica's flush, and the answer) is logged by no one as
    // stored; its worker sends it again and the next coordinator answers "duplicate",
    // or a heartbeat first tells the worker the lease is settled ("revoked").
    let duplicated: BTreeSet<u64> = c
        .iter()
        .filter(|e| e.name == "duplicate")
        .chain(w.iter().filter(|e| e.name == "revoked"))
        .map(|e| e.u64("lease"))
        .collect();
    for (id, _) in &jobs {
        let stored = stored_per_job.get(&(*id as u64)).copied().unwrap_or(0);
        let lease = result_of[&(*id as u64)];
        assert!(
            stored == 1 || (stored == 0 && duplicated.contains(&lease)),
            "invariant 1: job {id} stored once (stored {stored} times; its result lease {lease} \
             answered as a duplicate or revoked: {})",
            duplicated.contains(&lease)
        );
    }
    // 3. Every accepted result is the stored one.
    for e in w.iter().filter(|e| e.name == "accepted") {
        let lease = e.u64("lease");
        let job = lease_job[&lease];
        assert_eq!(result_of.get(&job), Some(&lease), "invariant 3: the result of lease {lease} (job {job}) was acknowledged but is not stored");
    }
    // 4. Each lease resumed from the newest checkpoint stored for its job before its grant.
    let mut newest: HashMap<u64, String> = HashMap::new();
    let mut sent: HashMap<u64, String> = HashMap::new();
    for e in &c {
        match e.name.as_str() {
            "checkpoint" => {
                let lease = e.u64("lease");
                newest.insert(lease_job[&lease], e.fields["hash"].clone());
            }
            "granted" => {
                let (lease, job) = (e.u64("lease"), e.u64("job"));
                let expect = newest.get(&job).cloned().unwrap_or_else(|| "none".into());
                assert_eq!(e.fields["resumed_from"], expect, "invariant 4: lease {lease} of job {job} was sent another checkpoint than the newest stored");
                sent.insert(lease, expect);
            }
            _ => {}
        }
    }
    let mut resumed = BTreeSet::new();
    for e in w.iter().filter(|e| e.name == "leased") {
        let lease = e.u64("lease");
        let got = &e.fields["resumed_from"];
        assert_eq!(Some(got), sent.get(&lease), "invariant 4: lease {lease} resumed from {got}, not from the newest acknowledged checkpoint");
        if got != "none" {
            resumed.insert(lease);
        }
    }
    let accepted: BTreeSet<u64> = w
        .iter()
        .filter(|e| e.name == "accepted")
        .map(|e| e.u64("lease"))
        .collect();
    let learned: BTreeSet<u64> = c
        .iter()
        .filter(|e| e.name == "duplicate")
        .chain(w.iter().filter(|e| e.name == "revoked"))
        .map(|e| e.u64("lease"))
        .collect();
    // A stored result's answer was lost when its worker never saw it accepted, or sent
    // it again (the repeat is answered as a duplicate, and that answer is "accepted").
    let lost: Vec<u64> = c
        .iter()
        .filter(|e| e.name == "stored")
        .map(|e| e.u64("lease"))
        .filter(|l| !accepted.contains(l) || learned.contains(l))
        .collect();
    Checked {
        answers_lost: lost.len(),
        answers_lost_then_learned: lost.iter().filter(|l| learned.contains(l)).count(),
        granted: c.iter().filter(|e| e.name == "granted").count(),
        fenced: c.iter().filter(|e| e.name == "fenced").count(),
        duplicates: c.iter().filter(|e| e.name == "duplicate").count(),
        resumed: resumed.len(),
        checkpoints: w.iter().filter(|e| e.name == "checkpointed").count(),
    }
}
