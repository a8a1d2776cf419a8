//! The counting evaluator a single-objective method's step is handed: every call of the
//! objective is counted and archived, so evaluation counts and the best point follow
//! the reference's bookkeeping whichever method asks.
//!
//! Its own module so that the methods (`gss`, `snes`, `de`) and the run loop that
//! drives them (`single`) all depend on it, and not on each other.

use super::toplist::TopList;
use super::{sanitize, SearchSpace};
use crate::rng::Rng;

/// The counting evaluator handed to a method's step.
pub struct Evaluator<'a> {
    pub(super) space: &'a SearchSpace,
    pub(super) rng: &'a mut Rng,
    archive: &'a mut TopList,
    evaluations: &'a mut u64,
    f: &'a mut dyn FnMut(&[f64]) -> f64,
}

impl<'a> Evaluator<'a> {
    /// An evaluator over a run's space, random stream, archive and evaluation count.
    pub(super) fn new(
        space: &'a SearchSpace,
        rng: &'a mut Rng,
        archive: &'a mut TopList,
        evaluations: &'a mut u64,
        f: &'a mut dyn FnMut(&[f64]) -> f64,
    ) -> Self {
        Self {
            space,
            rng,
            archive,
            evaluations,
            f,
        }
    }

    /// Evaluates a point: calls the objective, counts it, archives it.
    pub(super) fn eval(&mut self, x: &[f64]) -> f64 {
        let v = sanitize((self.f)(x));
        *self.evaluations += 1;
        self.archive.add(v, x, *self.evaluations);
        v
    }
}
