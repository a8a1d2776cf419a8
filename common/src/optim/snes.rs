//! Separable natural evolution strategies (`optimizers.md` §4).

use serde::{Deserialize, Serialize};

use super::evaluator::Evaluator;
use crate::math;

/// `max_sigma`.
const MAX_SIGMA: f64 = 1e10;
/// μ learning rate.
const ETA_MU: f64 = 1.0;

/// The state of a separable NES run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Snes {
    mu: Vec<f64>,
    sigma: Vec<f64>,
    lambda: usize,
    eta_sigma: f64,
    utilities: Vec<f64>,
}

/// `λ = 4 + ceil(ln(3d))`.
pub(super) fn lambda(d: usize) -> usize {
    4 + math::ln(3.0 * d as f64).ceil() as usize
}

/// Log-shaped fitness utilities: `max(0, ln(λ/2 + 1) − ln k)`, normalised to sum 1, minus 1/λ.
pub(super) fn utilities(lambda: usize) -> Vec<f64> {
    let raw: Vec<f64> = (1..=lambda)
        .map(|k| (math::ln(lambda as f64 / 2.0 + 1.0) - math::ln(k as f64)).max(0.0))
        .collect();
    let sum: f64 = raw.iter().sum();
    raw.iter().map(|u| u / sum - 1.0 / lambda as f64).collect()
}

impl Snes {
    /// μ starts at one uniform point, σ at 1 in every dimension whatever the box size.
    pub(super) fn new(ev: &mut Evaluator<'_>) -> Self {
        let d = ev.space.dims();
        let mu = ev.space.uniform_point(ev.rng);
        let lambda = lambda(d);
        Self {
            mu,
            sigma: vec![1.0; d],
            lambda,
            eta_sigma: (3.0 + math::ln(d as f64)) / (5.0 * (d as f64).sqrt()),
            utilities: utilities(lambda),
        }
    }

    pub(super) fn step(&mut self, ev: &mut Evaluator<'_>) {
        let d = self.mu.len();
        // S is d × λ, filled column by column (Julia's column-major randn).
        let s: Vec<Vec<f64>> = (0..self.lambda)
            .map(|_| (0..d).map(|_| ev.rng.normal()).collect())
            .collect();
        let candidates: Vec<Vec<f64>> = s
            .iter()
            .map(|sk| {
                let mut x: Vec<f64> = (0..d).map(|i| self.mu[i] + self.sigma[i] * sk[i]).collect();
                ev.space.random_bound(&mut x, &self.mu, ev.rng);
                x
            })
            .collect();
        let fitness: Vec<f64> = candidates.iter().map(|x| ev.eval(x)).collect();
        let mut ranked: Vec<usize> = (0..self.lambda).collect();
        ranked.sort_by(|&a, &b| fitness[a].total_cmp(&fitness[b])); // stable
        let mut w = vec![0.0; self.lambda];
        for (r, &k) in ranked.iter().enumerate() {
            w[k] = self.utilities[r];
        }
        // The gradients use the unclipped S (a reference quirk).
        let g_mu: Vec<f64> = (0..d)
            .map(|i| (0..self.lambda).map(|k| s[k][i] * w[k]).sum())
            .collect();
        let g_sigma: Vec<f64> = (0..d)
            .map(|i| {
                (0..self.lambda)
                    .map(|k| (s[k][i] * s[k][i] - 1.0) * w[k])
                    .sum()
            })
            .collect();
        let old_mu = self.mu.clone();
        let mut mu: Vec<f64> = (0..d)
            .map(|i| self.mu[i] + ETA_MU * (self.sigma[i] * g_mu[i]))
            .collect();
        for i in 0..d {
            self.sigma[i] = (self.sigma[i] * math::exp(0.5 * self.eta_sigma * g_sigma[i]))
                .clamp(0.0, MAX_SIGMA);
        }
        ev.space.random_bound(&mut mu, &old_mu, ev.rng);
        self.mu = mu;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_at_two_dimensions_match_the_reference() {
        assert_eq!(lambda(2), 6);
        let u = utilities(6);
        let expected = [
            0.418978, 0.126156, -0.045134, -0.166667, -0.166667, -0.166667,
        ];
        for (a, b) in u.iter().zip(expected) {
            assert!((a - b).abs() < 1e-6, "{u:?}");
        }
        assert!(u.iter().sum::<f64>().abs() < 1e-12);
        assert!(((3.0 + 2f64.ln()) / (5.0 * 2f64.sqrt()) - 0.52229).abs() < 1e-5);
    }
}
