//! The single-objective `TopListArchive` of BlackBoxOptim (`optimizers.md` §1.4).

use serde::{Deserialize, Serialize};

/// Capacity of the reference's default top list.
pub const CAPACITY: usize = 10;

/// One archived point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// The point.
    pub x: Vec<f64>,
    /// Its fitness.
    pub fitness: f64,
    /// The evaluation count when it was archived.
    pub evaluation: u64,
}

/// The 10 best points seen, best first, plus the history of strict improvements.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TopList {
    entries: Vec<Entry>,
    /// Fitness after each strict improvement of the best.
    history: Vec<f64>,
}

impl TopList {
    /// Offers a point; it enters if the list is not full or it beats the worst, at the
    /// first position whose fitness is not smaller (so a tie with the best goes in front).
    pub fn add(&mut self, fitness: f64, x: &[f64], evaluation: u64) {
        if self.entries.len() >= CAPACITY && fitness >= self.entries[CAPACITY - 1].fitness {
            return;
        }
        if self.entries.first().is_none_or(|b| fitness < b.fitness) {
            self.history.push(fitness);
        }
        let at = self.entries.partition_point(|e| e.fitness < fitness);
        self.entries.insert(
            at,
            Entry {
                x: x.to_vec(),
                fitness,
                evaluation,
            },
        );
        self.entries.truncate(CAPACITY);
    }

    /// The best entry.
    pub fn best(&self) -> Option<&Entry> {
        self.entries.first()
    }

    /// All entries, best first.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// `|last − previous|` of the improvement history (infinite with fewer than two).
    pub fn delta_fitness(&self) -> f64 {
        match self.history.len() {
            0 | 1 => f64::INFINITY,
            n => (self.history[n - 1] - self.history[n - 2]).abs(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_ten_best_sorted_and_ties_go_in_front() {
        let mut t = TopList::default();
        for (i, f) in [5.0, 3.0, 9.0, 1.0, 7.0, 2.0, 8.0, 6.0, 4.0, 10.0, 11.0, 0.5]
            .iter()
            .enumerate()
        {
            t.add(*f, &[i as f64], i as u64 + 1);
        }
        let fs: Vec<f64> = t.entries().iter().map(|e| e.fitness).collect();
        assert_eq!(fs, vec![0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        t.add(0.5, &[99.0], 13);
        assert_eq!(
            t.best().unwrap().x,
            vec![99.0],
            "a tie with the best becomes the best"
        );
        t.add(9.0, &[100.0], 14);
        assert!(
            t.entries().iter().all(|e| e.x != vec![100.0]),
            "a tie with the worst of a full list stays out"
        );
        assert_eq!(t.delta_fitness(), 0.5);
    }
}
