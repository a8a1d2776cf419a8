//! ε-box indexed fitness and the box comparison of Borg (`optimizers.md` §6.2).

use serde::{Deserialize, Serialize};

/// `10 · eps(Float64)`, the reference's tolerance in index and distance computations.
const TEN_EPS: f64 = 10.0 * f64::EPSILON;

/// A multi-objective fitness with its ε-box index (all objectives minimised).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndexedFitness {
    /// The objective values as evaluated.
    pub orig: Vec<f64>,
    /// Their sum (the aggregate).
    pub agg: f64,
    /// `floor(f_i / ε_i + 10 eps)` per objective (`i64::MAX` for NaN).
    pub index: Vec<i64>,
    /// Distance from the box corner, in ε units: `sqrt(Σ (f_i/ε_i − idx_i)²)`.
    pub dist: f64,
}

impl IndexedFitness {
    /// Indexes an objective vector with box sizes `eps`.
    pub fn new(orig: Vec<f64>, eps: &[f64]) -> Self {
        let agg = orig.iter().sum();
        let index: Vec<i64> = orig
            .iter()
            .zip(eps)
            .map(|(&f, &e)| {
                if f.is_nan() {
                    i64::MAX
                } else {
                    // `as` saturates at the i64 range (the reference clamps and warns).
                    (f / e + TEN_EPS).floor() as i64
                }
            })
            .collect();
        let dist = orig
            .iter()
            .zip(eps)
            .zip(&index)
            .map(|((&f, &e), &i)| {
                let r = f / e - i as f64;
                r * r
            })
            .sum::<f64>()
            .sqrt();
        Self {
            orig,
            agg,
            index,
            dist,
        }
    }

    /// Whether every component is below `threshold`.
    pub fn count_below(&self, threshold: f64) -> usize {
        self.orig.iter().filter(|&&f| f < threshold).count()
    }
}

/// Pareto dominance of index vectors (minimising): −1 if `u` dominates, +1 if `v` does, 0 otherwise.
pub fn pareto_compare(u: &[i64], v: &[i64]) -> i32 {
    let (mut u_better, mut v_better) = (false, false);
    for (a, b) in u.iter().zip(v) {
        if a < b {
            u_better = true;
        } else if b < a {
            v_better = true;
        }
    }
    match (u_better, v_better) {
        (true, false) => -1,
        (false, true) => 1,
        _ => 0,
    }
}

/// `hat_compare_ϵ_box`: Pareto comparison of the boxes, or of the distances within one box.
pub fn hat_compare(u: &IndexedFitness, v: &IndexedFitness) -> i32 {
    if u.index == v.index {
        let diff = u.dist - v.dist;
        if diff < -TEN_EPS {
            -1
        } else if diff > TEN_EPS {
            1
        } else {
            0
        }
    } else {
        pareto_compare(&u.index, &v.index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fit(v: &[f64]) -> IndexedFitness {
        IndexedFitness::new(v.to_vec(), &vec![0.1; v.len()])
    }

    #[test]
    fn boxes_are_floor_of_value_over_epsilon() {
        let f = fit(&[0.05, 0.15, 0.3, 2.0]);
        // 0.3 / 0.1 = 2.9999999999999996 in doubles; the 10 eps nudge puts it in box 3.
        assert_eq!(f.index, vec![0, 1, 3, 20]);
        assert!((f.agg - 2.5).abs() < 1e-12);
        assert!((f.dist - (0.25f64 + 0.25).sqrt()).abs() < 1e-9);
        assert_eq!(fit(&[f64::NAN, 0.0]).index[0], i64::MAX);
    }

    #[test]
    fn comparison_is_pareto_on_boxes_then_distance_within_a_box() {
        assert_eq!(hat_compare(&fit(&[0.05, 0.05]), &fit(&[0.15, 0.25])), -1);
        assert_eq!(hat_compare(&fit(&[0.15, 0.25]), &fit(&[0.05, 0.05])), 1);
        assert_eq!(hat_compare(&fit(&[0.05, 0.25]), &fit(&[0.25, 0.05])), 0);
        assert_eq!(hat_compare(&fit(&[0.01, 0.01]), &fit(&[0.05, 0.05])), -1);
        assert_eq!(hat_compare(&fit(&[0.09, 0.09]), &fit(&[0.05, 0.05])), 1);
        assert_eq!(hat_compare(&fit(&[0.05, 0.05]), &fit(&[0.05, 0.05])), 0);
        // Same index vector in one dimension, better in another: box dominance.
        assert_eq!(hat_compare(&fit(&[0.05, 0.15]), &fit(&[0.05, 0.25])), -1);
    }
}
