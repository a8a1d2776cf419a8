//! The ε-box archive of Borg (`optimizers.md` §6.3).

use serde::{Deserialize, Serialize};

use super::fitness::{hat_compare, pareto_compare, IndexedFitness};
use crate::rng::Rng;

/// `MaxArchiveSize`.
pub const MAX_ARCHIVE_SIZE: usize = 100_000;

/// One archived point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Element {
    /// Its parameters.
    pub x: Vec<f64>,
    /// Its fitness.
    pub fitness: IndexedFitness,
    /// The operator that made it (0: initial population or restart mutant).
    pub tag: usize,
    /// Evaluation count when it was archived.
    pub evaluation: u64,
    /// Archive restarts at the time.
    pub restarts: u64,
}

/// What an offered candidate did to the archive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Added {
    /// Dominated by a frontier box, or not better within its box.
    Rejected,
    /// Replaced the frontier element of its own box (not ε-progress).
    Replaced,
    /// Took a new non-dominated box (ε-progress).
    Inserted,
}

/// The ε-box non-dominated archive.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpsBoxArchive {
    frontier: Vec<Element>,
    /// A copy of the best element (it may since have left the frontier; pitfall 9).
    best: Option<Element>,
    /// Candidates offered (one per evaluation).
    pub num_candidates: u64,
    /// `num_candidates` at the last ε-progress.
    pub last_progress: u64,
    /// Restarts told to the archive.
    pub restarts: u64,
    /// `num_candidates` at the last restart.
    pub last_restart: u64,
    /// Consecutive inserts while over `MaxArchiveSize`.
    pub overfull_inserts: u64,
}

impl EpsBoxArchive {
    /// Offers an evaluated candidate.
    pub fn add(
        &mut self,
        x: &[f64],
        fitness: IndexedFitness,
        tag: usize,
        evaluation: u64,
    ) -> Added {
        self.num_candidates += 1;
        if self
            .frontier
            .iter()
            .any(|e| pareto_compare(&e.fitness.index, &fitness.index) < 0)
        {
            return Added::Rejected;
        }
        let elem = Element {
            x: x.to_vec(),
            fitness,
            tag,
            evaluation,
            restarts: self.restarts,
        };
        let outcome = if let Some(pos) = self
            .frontier
            .iter()
            .position(|e| e.fitness.index == elem.fitness.index)
        {
            if hat_compare(&elem.fitness, &self.frontier[pos].fitness) < 0 {
                self.frontier[pos] = elem.clone();
                Added::Replaced
            } else {
                return Added::Rejected;
            }
        } else {
            self.last_progress = self.num_candidates;
            self.frontier
                .retain(|e| pareto_compare(&elem.fitness.index, &e.fitness.index) >= 0);
            self.frontier.push(elem.clone());
            if self.frontier.len() > MAX_ARCHIVE_SIZE {
                self.overfull_inserts += 1;
            } else {
                self.overfull_inserts = 0;
            }
            Added::Inserted
        };
        let becomes_best = match &self.best {
            None => true,
            Some(b) => b.fitness.index == elem.fitness.index || elem.fitness.agg < b.fitness.agg,
        };
        if becomes_best {
            self.best = Some(elem);
        }
        outcome
    }

    /// The non-dominated elements kept, one per occupied ε-box.
    pub fn frontier(&self) -> &[Element] {
        &self.frontier
    }

    /// Number of frontier elements.
    pub fn len(&self) -> usize {
        self.frontier.len()
    }

    /// Whether the frontier is empty.
    pub fn is_empty(&self) -> bool {
        self.frontier.is_empty()
    }

    /// The best element (`best_front_elem`).
    pub fn best(&self) -> Option<&Element> {
        self.best.as_ref()
    }

    /// A random frontier element (uniform; see `REFERENCE_DIFFERENCES`).
    pub fn random_element(&self, rng: &mut Rng) -> &Element {
        &self.frontier[rng.below(self.frontier.len())]
    }

    /// Operator credit: for each tag > 0 on the frontier, `θ^(restarts − elem.restarts)`.
    pub fn tag_counts(&self, theta: f64, operators: usize) -> Vec<f64> {
        let mut c = vec![0.0; operators];
        for e in &self.frontier {
            if e.tag > 0 && e.tag <= operators {
                c[e.tag - 1] += theta.powi((self.restarts - e.restarts) as i32);
            }
        }
        c
    }

    /// Notes a restart.
    pub fn note_restart(&mut self) {
        self.restarts += 1;
        self.last_restart = self.num_candidates;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fit(v: &[f64]) -> IndexedFitness {
        IndexedFitness::new(v.to_vec(), &vec![0.1; v.len()])
    }

    #[test]
    fn insertion_replacement_rejection_and_best() {
        let mut a = EpsBoxArchive::default();
        assert_eq!(a.add(&[0.0], fit(&[0.55, 0.55]), 0, 1), Added::Inserted);
        assert_eq!(a.best().unwrap().fitness.orig, vec![0.55, 0.55]);
        // A non-dominated new box: ε-progress, and a smaller sum makes it best.
        assert_eq!(a.add(&[1.0], fit(&[0.05, 0.95]), 1, 2), Added::Inserted);
        assert_eq!(a.len(), 2);
        assert_eq!(a.best().unwrap().x, vec![1.0]);
        assert_eq!(a.last_progress, 2);
        // Dominated by the box of the first: rejected, no progress.
        assert_eq!(a.add(&[2.0], fit(&[0.65, 0.75]), 2, 3), Added::Rejected);
        assert_eq!((a.len(), a.last_progress, a.num_candidates), (2, 2, 3));
        // Same box as the first, closer to its corner: replaces it, not progress.
        assert_eq!(a.add(&[3.0], fit(&[0.51, 0.51]), 3, 4), Added::Replaced);
        assert_eq!(a.last_progress, 2);
        assert!(a.frontier().iter().any(|e| e.x == vec![3.0]));
        // Same box, farther: rejected.
        assert_eq!(a.add(&[4.0], fit(&[0.59, 0.59]), 3, 5), Added::Rejected);
        // Dominates both boxes: they are removed.
        assert_eq!(a.add(&[5.0], fit(&[0.01, 0.01]), 4, 6), Added::Inserted);
        assert_eq!(a.len(), 1);
        assert_eq!(a.best().unwrap().x, vec![5.0]);
        let c = a.tag_counts(0.9, 7);
        assert_eq!(c[3], 1.0);
        assert_eq!(c.iter().sum::<f64>(), 1.0);
    }

    #[test]
    fn best_can_outlive_its_frontier_membership() {
        let mut a = EpsBoxArchive::default();
        a.add(&[0.0], fit(&[0.10, 0.10]), 1, 1); // box (1, 1), sum 0.2
                                                 // Box (0, 1) dominates box (1, 1), but its sum 0.28 is not smaller: the best stays.
        assert_eq!(a.add(&[1.0], fit(&[0.09, 0.19]), 1, 2), Added::Inserted);
        assert_eq!(a.len(), 1);
        assert_eq!(a.frontier()[0].x, vec![1.0]);
        assert_eq!(
            a.best().unwrap().x,
            vec![0.0],
            "pitfall 9: best is off the frontier"
        );
    }
}
