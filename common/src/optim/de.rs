//! Differential evolution: DE/rand/1/bin, its adaptive radius-limited variant, and
//! DE/rand/2/bin, the one the paper's reference code ran (`optimizers.md` §3).
//!
//! DE/rand/2/bin as BlackBoxOptim.jl defines it (`de_rand_2_bin` in
//! `src/differential_evolution.jl`: `DiffEvoOpt` with `SimpleSelector` and
//! `DiffEvoRandBin{5}` of `src/genetic_operators/crossover/differential_evolution_crossover.jl`):
//! - the selector draws 1 + 5 = 6 distinct indices without replacement, in random order;
//!   the first five are the parents `p1..p5`, the last the target `t` (`evolve`:
//!   `parent_indices = indices[1:5]`, `target_index = indices[end]`);
//! - the trial starts as a copy of the target; `j*` is drawn uniformly from `1..D`; for
//!   each coordinate `i`, if `i == j*` or (a uniform drawn then) `U <= CR`, the
//!   coordinate becomes the donor `x[p3,i] + F·(x[p1,i] − x[p2,i]) + F·(x[p4,i] − x[p5,i])`,
//!   evaluated left to right as Julia's `a + b + c` is (`(a + b) + c`, no fused
//!   multiply-add); otherwise it keeps the target's value;
//! - F = 0.6 and CR = 0.7 (`DEX_DefaultOptions`), RandomBound with the target as
//!   reference, and the same evaluation and acceptance as DE/rand/1/bin (below).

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
    /// `de_rand_2_bin`: simple selector over five parents and the target, F = 0.6, CR = 0.7.
    Rand2,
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

    /// Picks the parents and, last, the target: (p1, p2, p3, t) or (p1, .., p5, t).
    fn select(&self, rng: &mut Rng) -> Vec<usize> {
        let n = self.population.len();
        match self.variant {
            DeVariant::Classic => rng.sample_distinct(n, 4),
            DeVariant::Rand2 => rng.sample_distinct(n, 6),
            DeVariant::AdaptiveRadiusLimited => {
                let radius = SAMPLER_RADIUS.max(4 + 2).min(n);
                let start = rng.below(n);
                rng.sample_distinct(radius, 4)
                    .into_iter()
                    .map(|o| (start + o) % n)
                    .collect()
            }
        }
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
            DeVariant::Classic | DeVariant::Rand2 => usize::MAX,
            DeVariant::AdaptiveRadiusLimited => 4,
        }
    }

    /// Coordinate `i` of the donor from the parents `idx` (the target last, unused):
    /// `x3 + F(x1 − x2)` for rand/1, `(x3 + F(x1 − x2)) + F(x4 − x5)` for rand/2.
    fn donor(&self, idx: &[usize], f: f64, i: usize) -> f64 {
        let x = |k: usize| self.population[idx[k]][i];
        let rand1 = x(2) + f * (x(0) - x(1));
        match self.variant {
            DeVariant::Classic | DeVariant::AdaptiveRadiusLimited => rand1,
            DeVariant::Rand2 => rand1 + f * (x(3) - x(4)),
        }
    }

    pub(super) fn step(&mut self, ev: &mut Evaluator<'_>) {
        let n = self.population.len();
        if self.variant == DeVariant::AdaptiveRadiusLimited && self.fs.is_empty() {
            self.fs = (0..n).map(|_| draw_f(ev.rng)).collect();
            self.crs = (0..n).map(|_| draw_cr(ev.rng)).collect();
        }
        let idx = self.select(ev.rng);
        let t = idx[idx.len() - 1];
        let (f, cr) = match self.variant {
            DeVariant::Classic | DeVariant::Rand2 => (F, CR),
            DeVariant::AdaptiveRadiusLimited => (self.fs[t], self.crs[t]),
        };
        let target = &self.population[t];
        let d = target.len();
        let mut y = target.clone();
        let jstar = ev.rng.below(d);
        for i in 0..d {
            // Short-circuit: no uniform is drawn for the forced coordinate.
            if i == jstar || ev.rng.uniform() <= cr {
                y[i] = self.donor(&idx, f, i);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::space::SearchSpace;
    use crate::optim::toplist::TopList;

    /// One DE/rand/2/bin step against the step computed by hand from the same draws:
    /// six distinct indices (five parents, then the target), `j*`, one uniform per
    /// other coordinate, the donor `(x3 + F(x1 − x2)) + F(x4 − x5)` where chosen, the
    /// target's value elsewhere; the trial and the unevaluated target are both scored
    /// (two evaluations), and the better-or-equal trial replaces the target.
    #[test]
    fn rand_2_bin_step_is_the_hand_computed_one() {
        let space = SearchSpace::uniform_box(3, -1.0, 1.0).unwrap();
        // A population whose members are easy to tell apart and whose donors stay in
        // the box: x_k = (k, −k, k/2) / 100.
        let population: Vec<Vec<f64>> = (0..50)
            .map(|k| {
                let k = k as f64 / 100.0;
                vec![k, -k, k / 2.0]
            })
            .collect();
        let mut de = De {
            variant: DeVariant::Rand2,
            fitness: vec![None; 50],
            population: population.clone(),
            fs: Vec::new(),
            crs: Vec::new(),
        };
        let seed = Rng::for_job(7, "de_rand_2_bin hand step");

        // By hand, from a copy of the stream.
        let mut r = seed.clone();
        let idx = r.sample_distinct(50, 6);
        let (p, t) = (&idx[..5], idx[5]);
        let jstar = r.below(3);
        let mut expected = population[t].clone();
        for (i, e) in expected.iter_mut().enumerate() {
            if i == jstar || r.uniform() <= 0.7 {
                let x = |k: usize| population[p[k]][i];
                *e = x(2) + 0.6 * (x(0) - x(1)) + 0.6 * (x(3) - x(4));
            }
        }
        assert!(
            expected.iter().all(|v| v.abs() <= 1.0),
            "the donor stays in the box"
        );
        assert_ne!(expected, population[t]);

        // The step, with an objective that prefers the trial (the sum of coordinates
        // is lower for it whenever it is smaller; make it win by scoring the target +inf).
        let mut rng = seed.clone();
        let (mut archive, mut evaluations) = (TopList::default(), 0);
        let target = population[t].clone();
        let mut seen = Vec::new();
        let mut f = |x: &[f64]| {
            seen.push(x.to_vec());
            if x == target.as_slice() {
                f64::INFINITY
            } else {
                1.0
            }
        };
        let mut ev = Evaluator::new(&space, &mut rng, &mut archive, &mut evaluations, &mut f);
        de.step(&mut ev);
        assert_eq!(evaluations, 2, "the trial and the never-scored target");
        assert_eq!(
            seen,
            vec![expected.clone(), target],
            "trial first, then the target"
        );
        assert_eq!(de.population[t], expected, "the trial replaced the target");
        assert_eq!(de.fitness[t], Some(1.0));
        assert_eq!(rng, r, "no draw more or less than by hand");
    }

    /// DE/rand/1/bin's donor is the three-parent one, from four distinct indices.
    #[test]
    fn rand_1_bin_draws_four_indices_and_rand_2_six() {
        let de = |variant| De {
            variant,
            fitness: vec![None; 50],
            population: vec![vec![0.0]; 50],
            fs: Vec::new(),
            crs: Vec::new(),
        };
        let mut a = Rng::for_job(1, "select");
        assert_eq!(de(DeVariant::Classic).select(&mut a).len(), 4);
        assert_eq!(de(DeVariant::Rand2).select(&mut a).len(), 6);
        let six = de(DeVariant::Rand2).select(&mut a);
        let mut d = six.clone();
        d.sort_unstable();
        d.dedup();
        assert_eq!(d.len(), 6, "distinct: {six:?}");
    }
}
