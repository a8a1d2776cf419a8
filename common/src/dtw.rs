//! Dynamic time warping (Giorgino 2009, R package `dtw`) with the symmetric step
//! pattern (`symmetric2`) and absolute-difference local cost, in linear memory.
//!
//! The cumulative cost is `g[i][j] = d(i,j) + min(g[i-1][j], g[i][j-1]) ` for the
//! horizontal and vertical moves and `g[i-1][j-1] + 2 d(i,j)` for the diagonal, with
//! `g[0][0] = d(0,0)`. The normalised distance is `g[n-1][m-1] / (n + m)`.

/// The normalised DTW distance between two signals (`NaN` if either is empty).
pub fn dtw_normalized(x: &[f64], y: &[f64]) -> f64 {
    let (n, m) = (x.len(), y.len());
    if n == 0 || m == 0 {
        return f64::NAN;
    }
    dtw_distance(x, y) / (n + m) as f64
}

/// The unnormalised DTW distance (cumulative cost of the best warping path).
pub fn dtw_distance(x: &[f64], y: &[f64]) -> f64 {
    let m = y.len();
    let mut prev = vec![f64::INFINITY; m];
    let mut cur = vec![f64::INFINITY; m];
    for (i, &xi) in x.iter().enumerate() {
        for j in 0..m {
            let d = (xi - y[j]).abs();
            cur[j] = if i == 0 && j == 0 {
                d
            } else {
                let up = if i > 0 { prev[j] + d } else { f64::INFINITY };
                let left = if j > 0 { cur[j - 1] + d } else { f64::INFINITY };
                let diag = if i > 0 && j > 0 { prev[j - 1] + 2.0 * d } else { f64::INFINITY };
                up.min(left).min(diag)
            };
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[m - 1]
}

/// The homeostasis score of one design (model.md §6): for each sensor, the mean
/// normalised DTW distance over the 6 pairs of environments; then the mean over sensors.
///
/// `signals[k][s]` is sensor `s`'s reading over time in environment `k`.
pub fn homeostasis_score(signals: &[[Vec<f64>; 2]; 4]) -> f64 {
    let mut total = 0.0;
    for s in 0..2 {
        let mut sum = 0.0;
        for a in 0..4 {
            for b in a + 1..4 {
                sum += dtw_normalized(&signals[a][s], &signals[b][s]);
            }
        }
        total += sum / 6.0;
    }
    total / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Full-matrix DTW, written independently, for cross-checking.
    fn dtw_full(x: &[f64], y: &[f64]) -> f64 {
        let (n, m) = (x.len(), y.len());
        let mut g = vec![vec![f64::INFINITY; m]; n];
        for i in 0..n {
            for j in 0..m {
                let d = (x[i] - y[j]).abs();
                if i == 0 && j == 0 {
                    g[i][j] = d;
                    continue;
                }
                let mut best = f64::INFINITY;
                if i > 0 {
                    best = best.min(g[i - 1][j] + d);
                }
                if j > 0 {
                    best = best.min(g[i][j - 1] + d);
                }
                if i > 0 && j > 0 {
                    best = best.min(g[i - 1][j - 1] + 2.0 * d);
                }
                g[i][j] = best;
            }
        }
        g[n - 1][m - 1]
    }

    #[test]
    fn hand_computed_cases() {
        assert_eq!(dtw_distance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 0.0);
        // One cell: d = |0 - 1| = 1, normalised by n + m = 2.
        assert_eq!(dtw_normalized(&[0.0], &[1.0]), 0.5);
        // x = [0, 1], y = [0, 0, 1]: path (0,0) (0,1) (1,2) costs 0 + 0 + 2·0 = 0.
        assert_eq!(dtw_distance(&[0.0, 1.0], &[0.0, 0.0, 1.0]), 0.0);
        // x = [0, 2], y = [1]: g(0,0) = 1, g(1,0) = 1 + 1 = 2; normalised 2 / 3.
        assert_eq!(dtw_distance(&[0.0, 2.0], &[1.0]), 2.0);
        assert!((dtw_normalized(&[0.0, 2.0], &[1.0]) - 2.0 / 3.0).abs() < 1e-15);
        // x = [1, 2], y = [3, 5]: g(0,0) = 2, g(0,1) = 2 + 4 = 6, g(1,0) = 2 + 1 = 3,
        // g(1,1) = min(6 + 3, 3 + 3, 2 + 2·3) = 6 (the path through (1,0) wins).
        assert_eq!(dtw_distance(&[1.0, 2.0], &[3.0, 5.0]), 6.0);
    }

    #[test]
    fn linear_memory_version_matches_the_full_matrix_and_is_symmetric() {
        let mut r = crate::rng::Rng::seed(4);
        for _ in 0..50 {
            let n = 1 + r.below(30);
            let m = 1 + r.below(30);
            let x: Vec<f64> = (0..n).map(|_| r.normal()).collect();
            let y: Vec<f64> = (0..m).map(|_| r.normal()).collect();
            assert_eq!(dtw_distance(&x, &y), dtw_full(&x, &y));
            assert!((dtw_distance(&x, &y) - dtw_distance(&y, &x)).abs() < 1e-12);
        }
    }

    #[test]
    fn homeostasis_of_identical_signals_is_zero() {
        let s = vec![1.0, 2.0, 3.0];
        let signals = [[s.clone(), s.clone()], [s.clone(), s.clone()], [s.clone(), s.clone()], [s.clone(), s.clone()]];
        assert_eq!(homeostasis_score(&signals), 0.0);
    }
}
