//! Borg's recombination and mutation operators (`optimizers.md` §6.5).
//!
//! Parents arrive in the reference's order: the tournament winners first, the archive
//! member last (`x_a`).

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::math;
use crate::optim::SearchSpace;
use crate::rng::Rng;

/// The seven recombination operators, in the reference's order (tags 1..=7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Operator {
    /// DE/rand/1/bin, CR 0.7, F 0.6.
    De,
    /// Simulated binary crossover, p 0.2, η 3.
    Sbx,
    /// Simplex crossover with 3 parents, ε 1.1.
    Spx3,
    /// Parent-centric crossover with 2 parents, ζ 0.1, η 0.5.
    Pcx2,
    /// Parent-centric crossover with 3 parents.
    Pcx3,
    /// Unimodal normal distribution crossover with 2 parents, ζ 0.5, η 0.1.
    Undx2,
    /// Unimodal normal distribution crossover with 3 parents.
    Undx3,
}

/// The operators in tag order.
pub const OPERATORS: [Operator; 7] = [
    Operator::De,
    Operator::Sbx,
    Operator::Spx3,
    Operator::Pcx2,
    Operator::Pcx3,
    Operator::Undx2,
    Operator::Undx3,
];

const DE_CR: f64 = 0.7;
const DE_F: f64 = 0.6;
const SBX_P: f64 = 0.2;
const SBX_ETA: f64 = 3.0;
const SPX_EPS: f64 = 1.1;
const PCX_ZETA: f64 = 0.1;
const PCX_ETA: f64 = 0.5;
const UNDX_ZETA: f64 = 0.5;
const UNDX_ETA: f64 = 0.1;

impl Operator {
    /// Number of parents the operator takes.
    pub fn parents(self) -> usize {
        match self {
            Operator::De | Operator::Spx3 | Operator::Pcx3 | Operator::Undx3 => 3,
            Operator::Sbx | Operator::Pcx2 | Operator::Undx2 => 2,
        }
    }

    /// The tag stored with the children (1-based position in [`OPERATORS`]).
    pub fn tag(self) -> usize {
        OPERATORS.iter().position(|&o| o == self).unwrap() + 1
    }

    /// Builds the children of `parents` (SBX makes two, every other operator one).
    pub fn apply(self, parents: &[&[f64]], rng: &mut Rng) -> Vec<Vec<f64>> {
        debug_assert_eq!(parents.len(), self.parents());
        match self {
            Operator::De => vec![de(parents, rng)],
            Operator::Sbx => sbx(parents[0], parents[1], rng),
            Operator::Spx3 => vec![spx(parents, rng)],
            Operator::Pcx2 | Operator::Pcx3 => vec![pcx(parents, rng)],
            Operator::Undx2 | Operator::Undx3 => vec![undx(parents, rng)],
        }
    }
}

fn de(p: &[&[f64]], rng: &mut Rng) -> Vec<f64> {
    let (x1, x2, xa) = (p[0], p[1], p[2]);
    let d = xa.len();
    let jstar = rng.below(d);
    (0..d)
        .map(|i| {
            if i == jstar || rng.uniform() <= DE_CR {
                xa[i] + DE_F * (x1[i] - x2[i])
            } else {
                xa[i]
            }
        })
        .collect()
}

fn sbx(x1: &[f64], xa: &[f64], rng: &mut Rng) -> Vec<Vec<f64>> {
    let d = x1.len();
    let (mut c1, mut c2) = (x1.to_vec(), xa.to_vec());
    for i in 0..d {
        if rng.uniform() <= SBX_P {
            let u = rng.uniform();
            let beta = if u < 0.5 {
                math::powf(2.0 * u, 1.0 / (SBX_ETA + 1.0))
            } else {
                math::powf(1.0 / (2.0 * (1.0 - u)), 1.0 / (SBX_ETA + 1.0))
            };
            let m = (x1[i] + xa[i]) / 2.0;
            let mut delta = (x1[i] - xa[i]) / 2.0;
            if rng.coin() {
                delta = -delta;
            }
            c1[i] = m + beta * delta;
            c2[i] = m - beta * delta;
        }
    }
    vec![c1, c2]
}

fn mean_of(p: &[&[f64]]) -> Vec<f64> {
    let d = p[0].len();
    (0..d)
        .map(|i| p.iter().map(|x| x[i]).sum::<f64>() / p.len() as f64)
        .collect()
}

fn spx(p: &[&[f64]], rng: &mut Rng) -> Vec<f64> {
    let d = p[0].len();
    let n = p.len();
    let center = mean_of(p);
    let mut c = vec![0.0; d];
    for i in 1..n {
        let r = math::powf(rng.uniform(), 1.0 / i as f64);
        for k in 0..d {
            c[k] = r * (SPX_EPS * (p[i - 1][k] - p[i][k]) + c[k]);
        }
    }
    (0..d)
        .map(|k| (1.0 - SPX_EPS) * center[k] + SPX_EPS * p[n - 1][k] + c[k])
        .collect()
}

/// Mean over coordinates of the row norms of `q` (the spread `sd`).
fn spread(q: &DMatrix<f64>) -> f64 {
    let rows = q.nrows();
    (0..rows).map(|r| q.row(r).norm()).sum::<f64>() / rows as f64
}

fn pcx(p: &[&[f64]], rng: &mut Rng) -> Vec<f64> {
    let d = p[0].len();
    let center = mean_of(p);
    let dvec: Vec<f64> = (0..d).map(|i| p[0][i] - center[i]).collect();
    let dnorm2: f64 = dvec.iter().map(|v| v * v).sum();
    let mut q = DMatrix::from_fn(d, p.len() - 1, |r, c| p[c + 1][r] - center[r]);
    if dnorm2 > 0.0 {
        for mut col in q.column_iter_mut() {
            let dot: f64 = col.iter().zip(&dvec).map(|(a, b)| a * b).sum();
            for (v, dv) in col.iter_mut().zip(&dvec) {
                *v -= dot / dnorm2 * dv;
            }
        }
    }
    let sd = spread(&q);
    let mut child = vec![0.0; d];
    if sd > 1e-8 {
        let svd = q.svd(true, false);
        let u = svd.u.expect("SVD with U requested");
        let s = &svd.singular_values;
        let snorm = s.norm();
        let scaled: Vec<f64> = s
            .iter()
            .map(|&sk| sk * sd * PCX_ZETA / snorm * rng.normal())
            .collect();
        for (k, sk) in scaled.iter().enumerate() {
            for i in 0..d {
                child[i] += u[(i, k)] * sk;
            }
        }
    }
    let n = rng.normal();
    for i in 0..d {
        child[i] += p[0][i] + (n * PCX_ETA) * dvec[i];
    }
    child
}

fn undx(p: &[&[f64]], rng: &mut Rng) -> Vec<f64> {
    let d = p[0].len();
    let center = mean_of(p);
    let q = DMatrix::from_fn(d, p.len(), |r, c| p[c][r] - center[r]);
    let sd = spread(&q);
    let svd = q.svd(true, false);
    let u = svd.u.expect("SVD with U requested");
    let s = &svd.singular_values;
    let snorm = s.norm();
    let mut child = center.clone();
    for k in 0..s.len().min(d).min(p.len()) {
        let shat = s[k] / snorm;
        let scale = if shat.abs() > 1e-8 {
            shat * UNDX_ZETA
        } else {
            UNDX_ETA
        };
        let sk = sd * rng.normal() * scale;
        for i in 0..d {
            child[i] += u[(i, k)] * sk;
        }
    }
    child
}

/// A mutation clock: mutates a coordinate every `ceil(−ln U / rate)` positions,
/// carrying the leftover over to the next vector (`optimizers.md` §6.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MutationClock {
    rate: f64,
    /// The next coordinate to mutate, 1-based, counted from the start of the next vector.
    next: u64,
}

impl MutationClock {
    /// Builds a clock; the first index, `1 + skip`, is drawn now (so it is never 1).
    pub fn new(rate: f64, rng: &mut Rng) -> Self {
        let mut c = Self { rate, next: 1 };
        c.next += c.skip(rng);
        c
    }

    fn skip(&self, rng: &mut Rng) -> u64 {
        (rng.exponential() / self.rate).ceil().max(1.0) as u64
    }

    /// Mutates `x` in place, coordinate by coordinate, with `mutate(i, value)`.
    pub fn apply(
        &mut self,
        x: &mut [f64],
        rng: &mut Rng,
        mut mutate: impl FnMut(usize, f64, &mut Rng) -> f64,
    ) {
        let d = x.len() as u64;
        while self.next <= d {
            let i = (self.next - 1) as usize;
            x[i] = mutate(i, x[i], rng);
            self.next += self.skip(rng);
        }
        self.next -= d;
    }
}

/// Polynomial mutation with index `eta` of one coordinate.
pub fn polynomial_mutation(v: f64, lo: f64, hi: f64, eta: f64, rng: &mut Rng) -> f64 {
    let u = 2.0 * rng.uniform();
    if u <= 1.0 {
        v + (math::powf(u, 1.0 / (1.0 + eta)) - 1.0) * (v - lo)
    } else {
        v + (1.0 - math::powf(2.0 - u, 1.0 / (1.0 + eta))) * (hi - v)
    }
}

/// The restart mutation: 0.75 polynomial (η 50) and 0.25 uniform, each behind its own clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RestartMutation {
    polynomial: MutationClock,
    uniform: MutationClock,
}

/// Polynomial mutation index of the restart mutation.
const PM_ETA: f64 = 50.0;

impl RestartMutation {
    /// Builds both clocks with rate `1 / D`.
    pub fn new(dims: usize, rng: &mut Rng) -> Self {
        let rate = 1.0 / dims as f64;
        Self {
            polynomial: MutationClock::new(rate, rng),
            uniform: MutationClock::new(rate, rng),
        }
    }

    /// Mutates a vector.
    pub fn apply(&mut self, x: &mut [f64], space: &SearchSpace, rng: &mut Rng) {
        if rng.uniform() < 0.75 {
            self.polynomial.apply(x, rng, |i, v, r| {
                polynomial_mutation(v, space.lo(i), space.hi(i), PM_ETA, r)
            });
        } else {
            self.uniform.apply(x, rng, |i, _, r| {
                space.lo(i) + r.uniform() * (space.hi(i) - space.lo(i))
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operators_produce_children_of_the_right_shape_and_finite() {
        let mut rng = Rng::seed(11);
        let space = SearchSpace::uniform_box(6, -0.5, 0.5).unwrap();
        for op in OPERATORS {
            for _ in 0..200 {
                let parents: Vec<Vec<f64>> = (0..op.parents())
                    .map(|_| space.uniform_point(&mut rng))
                    .collect();
                let refs: Vec<&[f64]> = parents.iter().map(|p| p.as_slice()).collect();
                let children = op.apply(&refs, &mut rng);
                assert_eq!(children.len(), if op == Operator::Sbx { 2 } else { 1 });
                for mut c in children {
                    assert_eq!(c.len(), 6);
                    assert!(c.iter().all(|v| v.is_finite()), "{op:?} {c:?}");
                    space.random_bound(&mut c, &parents[0], &mut rng);
                    assert!(
                        space.contains(&c),
                        "{op:?} child out of bounds after RandomBound: {c:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn de_and_spx_follow_their_formulas() {
        let mut rng = Rng::seed(5);
        let (x1, x2, xa) = ([1.0, 2.0], [0.5, 1.0], [0.0, 0.0]);
        let c = de(&[&x1, &x2, &xa], &mut rng);
        for i in 0..2 {
            assert!(c[i] == 0.0 || c[i] == DE_F * (x1[i] - x2[i]));
        }
        assert!(
            c.iter().any(|&v| v != 0.0),
            "the forced coordinate always changes"
        );
        // Identical parents: SPX returns the parent itself.
        let p = [0.25, -0.5];
        let s = spx(&[&p, &p, &p], &mut rng);
        assert!((s[0] - 0.25).abs() < 1e-12 && (s[1] + 0.5).abs() < 1e-12);
    }

    #[test]
    fn pcx2_moves_only_along_the_parent_line() {
        let mut rng = Rng::seed(6);
        let (a, b) = ([0.0, 0.0, 0.0], [1.0, 1.0, 0.0]);
        for _ in 0..50 {
            let c = pcx(&[&a, &b], &mut rng);
            assert!((c[0] - c[1]).abs() < 1e-12 && c[2].abs() < 1e-12, "{c:?}");
        }
    }

    #[test]
    fn mutation_clock_first_index_is_never_one_and_carries_over() {
        let mut rng = Rng::seed(9);
        for _ in 0..100 {
            let c = MutationClock::new(0.5, &mut rng);
            assert!(c.next >= 2);
        }
        let mut c = MutationClock { rate: 1.0, next: 3 };
        let mut x = [0.0; 2];
        let mut hits = 0;
        c.apply(&mut x, &mut rng, |_, v, _| {
            hits += 1;
            v + 1.0
        });
        assert_eq!(hits, 0);
        assert_eq!(
            c.next, 1,
            "index 3 of a 2-vector carries over as index 1 of the next"
        );
        let mut y = [0.0; 2];
        c.apply(&mut y, &mut rng, |_, v, _| v + 1.0);
        assert_eq!(y[0], 1.0);
        let space = SearchSpace::uniform_box(4, -1.0, 1.0).unwrap();
        for _ in 0..1000 {
            let v = polynomial_mutation(0.3, -1.0, 1.0, 50.0, &mut rng);
            assert!((-1.0..=1.0).contains(&v));
        }
        let mut m = RestartMutation::new(4, &mut rng);
        for _ in 0..100 {
            let mut z = space.uniform_point(&mut rng);
            m.apply(&mut z, &space, &mut rng);
            assert!(space.contains(&z));
        }
    }
}
