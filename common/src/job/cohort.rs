//! Training runs scored together (issue 33, point 3): several runs of one body share
//! the kernel's lane groups.
//!
//! Alone, a run's lookahead fills a batch with its own next candidates only: sixteen for
//! random search and DE, one poll of four for generating set search, one generation of
//! six for separable NES, and four trajectories each. A body's runs (its methods and
//! seeds) can fill one batch instead. Before a round of steps every run that needs
//! scores says which ([`TrainingJob::wanted`]); the candidates of all runs that share a
//! body, a simulation and a scoring are scored in one kernel call, and each run gets its
//! own back by position. Every lane of the kernel is one trajectory computed on its
//! own, so a candidate's scores are the same bits in whatever batch: each run stays the
//! one-run-at-a-time run, with the same steps, counts, results and checkpoints
//! (`common/tests/batching.rs`). Runs of different bodies in one cohort are scored in
//! one call per body.
//!
//! Nothing here is part of a job: a cohort is how a process steps the jobs it holds.

use super::training::TrainingJob;
use crate::sim::{Outcome, ENVIRONMENTS};

/// What [`prepare`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Prepared {
    /// Kernel calls made: one per body whose runs wanted scores.
    pub calls: usize,
    /// Candidates scored for each job, in the cohort's order (for sharing out the
    /// calls' CPU time among the jobs).
    pub scored: Vec<usize>,
}

/// Scores what every unfinished job in `jobs` needs for its next step, one kernel call
/// per body (jobs of one body, simulation and scoring share it). A job whose next
/// step's points are all scored is left alone.
pub fn prepare(jobs: &mut [&mut TrainingJob]) -> Prepared {
    let mut wanted: Vec<_> = jobs.iter_mut().map(|j| j.wanted()).collect();
    let mut done = Prepared {
        calls: 0,
        scored: wanted
            .iter()
            .map(|w| w.as_ref().map_or(0, |w| w.policies.len()))
            .collect(),
    };
    // One call per body: the first job still waiting names it, every later job of the
    // same body joins, in the cohort's order.
    while let Some(lead) = wanted.iter().position(Option::is_some) {
        let (design, params, scoring) = {
            let (d, p, s) = jobs[lead].scored_as();
            (*d, *p, *s)
        };
        let members: Vec<usize> = (lead..wanted.len())
            .filter(|&k| {
                wanted[k].is_some() && {
                    let (d, p, s) = jobs[k].scored_as();
                    *d == design
                        && *p == params
                        && s.engine == scoring.engine
                        && s.isa == scoring.isa
                }
            })
            .collect();
        let policies: Vec<_> = members
            .iter()
            .flat_map(|&k| wanted[k].as_ref().map_or(&[][..], |w| &w.policies[..]))
            .copied()
            .collect();
        let mut outcomes: Vec<[Outcome; ENVIRONMENTS]> = Vec::with_capacity(policies.len());
        scoring.score(&design, &policies, &params, &mut outcomes);
        let mut outcomes = outcomes.into_iter();
        for k in members {
            if let Some(w) = wanted[k].take() {
                let n = w.policies.len();
                jobs[k].fill(w, outcomes.by_ref().take(n));
            }
        }
        done.calls += 1;
    }
    done
}

/// Runs one step of every unfinished job in `jobs`, their scores prepared together;
/// returns true once every job is finished.
pub fn step(jobs: &mut [&mut TrainingJob]) -> bool {
    prepare(jobs);
    let mut done = true;
    for job in jobs.iter_mut() {
        if !job.is_done() {
            done &= job.step();
        }
    }
    done
}
