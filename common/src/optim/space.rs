//! Search spaces, sampling and the RandomBound embedding (`optimizers.md` §1.2–1.3).

use serde::{Deserialize, Serialize};

use crate::error::SpecError;
use crate::rng::Rng;

/// A box `[lo_i, hi_i]` per dimension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchSpace {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl SearchSpace {
    /// A box with one `(lo, hi)` range per dimension.
    pub fn new(ranges: &[(f64, f64)]) -> Result<Self, SpecError> {
        if ranges.is_empty() {
            return Err(SpecError::Invalid {
                name: "search space".into(),
                reason: "needs at least one dimension".into(),
            });
        }
        for (i, &(lo, hi)) in ranges.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(SpecError::Invalid {
                    name: format!("search range {i}"),
                    reason: format!("needs finite lo < hi, got ({lo}, {hi})"),
                });
            }
        }
        Ok(Self {
            lo: ranges.iter().map(|r| r.0).collect(),
            hi: ranges.iter().map(|r| r.1).collect(),
        })
    }

    /// The same range in every one of `d` dimensions.
    pub fn uniform_box(d: usize, lo: f64, hi: f64) -> Result<Self, SpecError> {
        Self::new(&vec![(lo, hi); d])
    }

    /// Number of dimensions.
    pub fn dims(&self) -> usize {
        self.lo.len()
    }

    /// Lower bound of dimension `i`.
    pub fn lo(&self, i: usize) -> f64 {
        self.lo[i]
    }

    /// Upper bound of dimension `i`.
    pub fn hi(&self, i: usize) -> f64 {
        self.hi[i]
    }

    /// Width of the narrowest dimension.
    pub fn min_width(&self) -> f64 {
        (0..self.dims())
            .map(|i| self.hi[i] - self.lo[i])
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether a point lies inside the box.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dims()
            && x.iter()
                .enumerate()
                .all(|(i, &v)| v >= self.lo[i] && v <= self.hi[i])
    }

    /// A uniform point: `x_i = lo_i + U·(hi_i − lo_i)`, dimension by dimension.
    pub fn uniform_point(&self, rng: &mut Rng) -> Vec<f64> {
        (0..self.dims())
            .map(|i| self.lo[i] + rng.uniform() * (self.hi[i] - self.lo[i]))
            .collect()
    }

    /// A Latin hypercube sample of `n` points, returned as `n` individuals.
    ///
    /// For each dimension in turn: `v_j = lo + (hi − lo)/n · (j + U_j)`, then a shuffle.
    pub fn latin_hypercube(&self, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
        let mut pop = vec![vec![0.0; self.dims()]; n];
        for i in 0..self.dims() {
            let w = (self.hi[i] - self.lo[i]) / n as f64;
            let mut v: Vec<f64> = (0..n)
                .map(|j| self.lo[i] + w * (j as f64 + rng.uniform()))
                .collect();
            rng.shuffle(&mut v);
            for (ind, vj) in pop.iter_mut().zip(v) {
                ind[i] = vj;
            }
        }
        pop
    }

    /// RandomBound: each coordinate outside the box is re-drawn uniformly between the
    /// violated bound and the reference's coordinate (the reference must lie inside).
    pub fn random_bound(&self, x: &mut [f64], reference: &[f64], rng: &mut Rng) {
        for i in 0..self.dims() {
            if x[i] < self.lo[i] {
                x[i] = self.lo[i] + rng.uniform() * (reference[i] - self.lo[i]);
            } else if x[i] > self.hi[i] {
                x[i] = self.hi[i] + rng.uniform() * (reference[i] - self.hi[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latin_hypercube_puts_one_point_in_each_stratum() {
        let s = SearchSpace::uniform_box(3, -1.0, 1.0).unwrap();
        let mut rng = Rng::seed(1);
        let pop = s.latin_hypercube(50, &mut rng);
        for i in 0..3 {
            let mut strata: Vec<usize> = pop
                .iter()
                .map(|x| ((x[i] + 1.0) / 2.0 * 50.0).floor() as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..50).collect::<Vec<_>>());
        }
    }

    #[test]
    fn random_bound_lands_between_bound_and_reference() {
        let s = SearchSpace::new(&[(-1.0, 1.0), (0.0, 2.0)]).unwrap();
        let mut rng = Rng::seed(2);
        for _ in 0..1000 {
            let mut x = vec![-3.0, 5.0];
            let r = [0.25, 0.5];
            s.random_bound(&mut x, &r, &mut rng);
            assert!(
                x[0] >= -1.0 && x[0] <= 0.25 && x[1] >= 0.5 && x[1] <= 2.0,
                "{x:?}"
            );
        }
        let mut inside = vec![0.5, 1.0];
        s.random_bound(&mut inside, &[0.0, 0.0], &mut rng);
        assert_eq!(inside, vec![0.5, 1.0]);
    }

    #[test]
    fn bad_ranges_are_rejected() {
        assert!(SearchSpace::new(&[]).is_err());
        assert!(SearchSpace::new(&[(1.0, 1.0)]).is_err());
        assert!(SearchSpace::new(&[(0.0, f64::NAN)]).is_err());
    }
}
