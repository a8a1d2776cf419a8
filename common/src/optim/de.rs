//! Differential evolution, DE/rand/1/bin and its adaptive radius-limited variant
//! (`optimizers.md` §3).

use serde::{Deserialize, Serialize};

use super::evaluator::Evaluator;
use crate::rng::Rng;

/// Fixed `F` of DE/rand/1/bin.
const F: f64 = 0.6;
/// Fixed `CR` of DE/rand/1/bin.
const CR: f64 = 0.7;
/// `SamplerRadius` of the radius-limited selector.
const SAMPLER_RADIUS: usize = 8;

/// Which DE.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub(super) enum DeVariant {
    /// `de_rand_1_bin`: simple selector, F = 0.6, CR = 0.7.
    Classic,
    /// `adaptive_de_rand_1_bin_radiuslimited`: radius-limited selector, per-individual F and CR.
    AdaptiveRadiusLimited,
}

/// The state of a DE run. Fitness `None` is the reference's "NA".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct De {
    variant: DeVariant,
    population: Vec<Vec<f64>>,
    fitness: Vec<Option<f64>>,
    /// Adaptive only: per-individual F and CR, drawn on the first step.
    fs: Vec<f64>,
    crs: Vec<f64>,
}

/// BimodalCauchy(l1, s1; l2, s2) with mixing 0.5, clamped above at 1 and redrawn at ≤ 0.
fn bimodal_cauchy(rng: &mut Rng, l1: f64, s1: f64, l2: f64, s2: f64) -> f64 {
    let (l, s) = if rng.uniform() < 0.5 {
        (l1, s1)
    } else {
        (l2, s2)
    };
    loop {
        let v = rng.cauchy(l, s);
        if v >= 1.0 {
            return 1.0;
        }
        if v > 0.0 {
            return v;
        }
    }
}

fn draw_f(rng: &mut Rng) -> f64 {
    bimodal_cauchy(rng, 0.65, 0.1, 1.0, 0.1)
}

fn draw_cr(rng: &mut Rng) -> f64 {
    bimodal_cauchy(rng, 0.1, 0.1, 0.95, 0.1)
}

impl De {
    /// A Latin hypercube population with every fitness NA; nothing is evaluated.
    pub(super) fn new(variant: DeVariant, size: usize, ev: &mut Evaluator<'_>) -> Self {
        let population = ev.space.latin_hypercube(size, ev.rng);
        Self {
            variant,
            fitness: vec![None; size],
            population,
            fs: Vec::new(),
            crs: Vec::new(),
        }
    }

    /// Picks (p1, p2, p3, target).
    fn select(&self, rng: &mut Rng) -> [usize; 4] {
        let n = self.population.len();
        let idx = match self.variant {
            DeVariant::Classic => rng.sample_distinct(n, 4),
            DeVariant::AdaptiveRadiusLimited => {
                let radius = SAMPLER_RADIUS.max(4 + 2).min(n);
                let start = rng.below(n);
                rng.sample_distinct(radius, 4)
                    .into_iter()
                    .map(|o| (start + o) % n)
                    .collect()
            }
        };
        [idx[0], idx[1], idx[2], idx[3]]
    }

    /// How many steps a lookahead predicts. A trial depends on the population and the
    /// random stream only, and the lookahead assumes every trial loses (its value is
    /// `+∞`), which leaves the population as it is; it is right until a trial wins
    /// (after the first pass over the population, when every fitness is known, wins are
    /// rare). For the classic variant a win changes one individual, so later trials stay
    /// right unless they draw it: many steps. The adaptive variant redraws F and CR
    /// after a lost trial and not after a won one, so a win shifts the random stream and
    /// every later prediction is wrong: four steps (measured best of 4, 8, 16, 32, 64 in
    /// BENCHMARKS.md, issue 20).
    pub(super) fn lookahead_steps(&self) -> usize {
        match self.variant {
            DeVariant::Classic => usize::MAX,
            DeVariant::AdaptiveRadiusLimited => 4,
        }
    }

    pub(super) fn step(&mut self, ev: &mut Evaluator<'_>) {
        let n = self.population.len();
        if self.variant == DeVariant::AdaptiveRadiusLimited && self.fs.is_empty() {
            self.fs = (0..n).map(|_| draw_f(ev.rng)).collect();
            self.crs = (0..n).map(|_| draw_cr(ev.rng)).collect();
        }
        let [p1, p2, p3, t] = self.select(ev.rng);
        let (f, cr) = match self.variant {
            DeVariant::Classic => (F, CR),
            DeVariant::AdaptiveRadiusLimited => (self.fs[t], self.crs[t]),
        };
        let target = &self.population[t];
        let d = target.len();
        let mut y = target.clone();
        let jstar = ev.rng.below(d);
        for i in 0..d {
            // Short-circuit: no uniform is drawn for the forced coordinate.
            if i == jstar || ev.rng.uniform() <= cr {
                y[i] =
                    self.population[p3][i] + f * (self.population[p1][i] - self.population[p2][i]);
            }
        }
        let target = self.population[t].clone();
        ev.space.random_bound(&mut y, &target, ev.rng);
        let trial_fitness = if y == target { self.fitness[t] } else { None };
        // rank_by_fitness!([trial, target]): evaluate the NA ones in order, then a stable sort.
        let fy = trial_fitness.unwrap_or_else(|| ev.eval(&y));
        let ft = self.fitness[t].unwrap_or_else(|| ev.eval(&target));
        // The freshly computed target fitness is discarded (the re-evaluation quirk).
        let trial_wins = fy <= ft;
        if trial_wins && y != target {
            self.population[t] = y;
            self.fitness[t] = Some(fy);
        } else if !trial_wins && self.variant == DeVariant::AdaptiveRadiusLimited {
            self.fs[t] = draw_f(ev.rng);
            self.crs[t] = draw_cr(ev.rng);
        }
    }
}
