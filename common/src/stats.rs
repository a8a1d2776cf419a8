//! Statistics of the report: Pearson correlation with its two-sided p-value, the
//! Mann–Whitney U test with SciPy's default method choice, and means with 95% t
//! confidence intervals. The distributions come from `statrs`.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

/// A correlation and its two-sided p-value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    /// Pearson's r.
    pub r: f64,
    /// Two-sided p-value (Student t, n − 2 degrees of freedom).
    pub p: f64,
    /// Number of pairs.
    pub n: usize,
}

/// Pearson's r of paired samples with its two-sided p-value; `None` with fewer than 3
/// pairs, unequal lengths, non-finite values, or a constant sample.
pub fn pearson(x: &[f64], y: &[f64]) -> Option<Correlation> {
    let n = x.len();
    if n < 3 || y.len() != n || x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    let mx = x.iter().sum::<f64>() / n as f64;
    let my = y.iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        return None;
    }
    let r = (sxy / (sxx.sqrt() * syy.sqrt())).clamp(-1.0, 1.0);
    let df = (n - 2) as f64;
    let p = if r.abs() == 1.0 {
        0.0
    } else {
        let t = r * (df / (1.0 - r * r)).sqrt();
        let dist = StudentsT::new(0.0, 1.0, df).ok()?;
        (2.0 * dist.sf(t.abs())).min(1.0)
    };
    Some(Correlation { r, p, n })
}

/// The p-value the paper's analysis gave a correlation: a two-sided Fisher z test,
/// `z = atanh(r)·√(n − 3)` against the standard normal, with `n` fixed (the reference
/// passes 6561 whatever the number of designs kept). `None` unless `n > 3` and |r| < 1.
pub fn fisher_p(r: f64, n: usize) -> Option<f64> {
    if n <= 3 || !r.is_finite() || r.abs() >= 1.0 {
        return None;
    }
    let z = r.atanh() * ((n - 3) as f64).sqrt();
    let normal = Normal::new(0.0, 1.0).ok()?;
    Some((2.0 * normal.sf(z.abs())).min(1.0))
}

/// The 95% confidence interval of a correlation `r` of `n` pairs, by Fisher's z:
/// `tanh(atanh(r) ± 1.96/√(n − 3))`. `None` unless `n > 3` and |r| < 1.
pub fn correlation_ci95(r: f64, n: usize) -> Option<(f64, f64)> {
    if n <= 3 || !r.is_finite() || r.abs() >= 1.0 {
        return None;
    }
    let normal = Normal::new(0.0, 1.0).ok()?;
    let half = normal.inverse_cdf(0.975) / ((n - 3) as f64).sqrt();
    let z = r.atanh();
    Some(((z - half).tanh(), (z + half).tanh()))
}

/// Spearman's rank correlation (Pearson's r of the ranks, ties at their mean rank) with
/// the t-distribution p-value of that r, as SciPy's `spearmanr` gives it.
pub fn spearman(x: &[f64], y: &[f64]) -> Option<Correlation> {
    if x.len() != y.len() || x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    pearson(&ranks(x).0, &ranks(y).0)
}

/// The difference of two means `mean(x) − mean(y)` with its 95% Welch interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanDifference {
    /// mean(x) − mean(y).
    pub difference: f64,
    /// Lower end of the 95% interval.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// `mean(x) − mean(y)` with a 95% Welch t interval; `None` with fewer than two values in
/// either sample or no spread in both.
pub fn mean_difference_ci95(x: &[f64], y: &[f64]) -> Option<MeanDifference> {
    let (nx, ny) = (x.len() as f64, y.len() as f64);
    if x.len() < 2 || y.len() < 2 {
        return None;
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let var =
        |v: &[f64], m: f64| v.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / (v.len() - 1) as f64;
    let (mx, my) = (mean(x), mean(y));
    let (vx, vy) = (var(x, mx) / nx, var(y, my) / ny);
    let se = (vx + vy).sqrt();
    if se == 0.0 {
        return None;
    }
    let df = (vx + vy).powi(2) / (vx * vx / (nx - 1.0) + vy * vy / (ny - 1.0));
    let t = StudentsT::new(0.0, 1.0, df).ok()?.inverse_cdf(0.975);
    let d = mx - my;
    Some(MeanDifference {
        difference: d,
        lo: d - t * se,
        hi: d + t * se,
    })
}

/// Which p-value computation a Mann–Whitney test used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MannWhitneyMethod {
    /// The exact null distribution of U.
    Exact,
    /// The normal approximation with tie and continuity corrections.
    Asymptotic,
}

/// The result of a two-sided Mann–Whitney U test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MannWhitney {
    /// U of the first sample (`R1 − n1(n1+1)/2`), as SciPy reports it.
    pub u: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// How p was computed.
    pub method: MannWhitneyMethod,
}

/// Mid-ranks (1-based) of the pooled sample, and the tie term `Σ (t³ − t)`.
fn ranks(pooled: &[f64]) -> (Vec<f64>, f64) {
    let mut idx: Vec<usize> = (0..pooled.len()).collect();
    idx.sort_by(|&a, &b| pooled[a].total_cmp(&pooled[b]));
    let mut r = vec![0.0; pooled.len()];
    let mut ties = 0.0;
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && pooled[idx[j + 1]] == pooled[idx[i]] {
            j += 1;
        }
        let mid = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = mid;
        }
        let t = (j - i + 1) as f64;
        ties += t * t * t - t;
        i = j + 1;
    }
    (r, ties)
}

/// The number of arrangements giving each U, for sample sizes `n1`, `n2`.
fn u_counts(n1: usize, n2: usize) -> Vec<f64> {
    // f[a][b] over U values, built up by the recurrence f(a,b,u) = f(a−1,b,u−b) + f(a,b−1,u).
    let max = n1 * n2;
    let mut table: Vec<Vec<Vec<f64>>> = vec![vec![Vec::new(); n2 + 1]; n1 + 1];
    for a in 0..=n1 {
        for b in 0..=n2 {
            let mut f = vec![0.0; a * b + 1];
            if a == 0 || b == 0 {
                f[0] = 1.0;
            } else {
                for (u, fu) in f.iter_mut().enumerate() {
                    let from_a = if u >= b {
                        table[a - 1][b].get(u - b).copied().unwrap_or(0.0)
                    } else {
                        0.0
                    };
                    let from_b = table[a][b - 1].get(u).copied().unwrap_or(0.0);
                    *fu = from_a + from_b;
                }
            }
            table[a][b] = f;
        }
    }
    let out = std::mem::take(&mut table[n1][n2]);
    debug_assert_eq!(out.len(), max + 1);
    out
}

/// The two-sided Mann–Whitney U test as SciPy's `mannwhitneyu` computes it by default
/// (`method="auto"`): exact when one sample has at most 8 values and there are no
/// ties, else the normal approximation with tie correction and continuity correction.
/// `None` when a sample is empty or holds a non-finite value.
pub fn mann_whitney(x: &[f64], y: &[f64]) -> Option<MannWhitney> {
    let (n1, n2) = (x.len(), y.len());
    if n1 == 0 || n2 == 0 || x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    let pooled: Vec<f64> = x.iter().chain(y).copied().collect();
    let (r, ties) = ranks(&pooled);
    let r1: f64 = r[..n1].iter().sum();
    let u1 = r1 - (n1 * (n1 + 1)) as f64 / 2.0;
    let u2 = (n1 * n2) as f64 - u1;
    let big = u1.max(u2);
    if n1.min(n2) <= 8 && ties == 0.0 {
        let counts = u_counts(n1, n2);
        let total: f64 = counts.iter().sum();
        let k = big.round() as usize;
        let sf: f64 = counts[k.min(counts.len())..].iter().sum::<f64>() / total;
        return Some(MannWhitney {
            u: u1,
            p: (2.0 * sf).min(1.0),
            method: MannWhitneyMethod::Exact,
        });
    }
    let n = (n1 + n2) as f64;
    let mu = (n1 * n2) as f64 / 2.0;
    let var = (n1 * n2) as f64 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)));
    let p = if var <= 0.0 {
        1.0
    } else {
        let z = (big - mu - 0.5) / var.sqrt();
        (2.0 * Normal::new(0.0, 1.0).ok()?.sf(z)).min(1.0)
    };
    Some(MannWhitney {
        u: u1,
        p,
        method: MannWhitneyMethod::Asymptotic,
    })
}

/// A mean with its 95% Student-t confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanCi {
    /// The sample mean.
    pub mean: f64,
    /// Lower end of the 95% interval (the mean itself for a single value).
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Sample size.
    pub n: usize,
}

/// The mean of a sample with a 95% t interval; `None` for an empty or non-finite sample.
pub fn mean_ci95(v: &[f64]) -> Option<MeanCi> {
    let n = v.len();
    if n == 0 || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return Some(MeanCi {
            mean,
            lo: mean,
            hi: mean,
            n,
        });
    }
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .ok()?
        .inverse_cdf(0.975);
    let half = t * (var / n as f64).sqrt();
    Some(MeanCi {
        mean,
        lo: mean - half,
        hi: mean + half,
        n,
    })
}

/// The exact two-sided sign test: the probability, under a fair coin, of a split of
/// `n = up + down` at least as uneven as the one seen (ties are left out by the caller).
/// `None` when `n = 0`.
pub fn sign_test(up: u64, down: u64) -> Option<f64> {
    let n = up + down;
    if n == 0 {
        return None;
    }
    let k = up.min(down);
    // P(X <= k) for X ~ Binomial(n, 1/2), summed in logs so that large n stays finite.
    let ln_half_n = n as f64 * std::f64::consts::LN_2;
    let mut ln_choose = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_choose - ln_half_n).exp();
    }
    Some((2.0 * tail).min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300)
    }

    #[test]
    fn fisher_p_interval_and_spearman_match_hand_values() {
        // r = 0.5, n = 6561: z = atanh(0.5)·√6558 = 0.549306·80.9815 = 44.48, p ≈ 0.
        assert!(fisher_p(0.5, 6561).unwrap() < 1e-300);
        // r = 0.1, n = 103: z = 0.100335·10 = 1.00335, p = 2·(1 − Φ(1.00335)) = 0.31570.
        assert!(close(fisher_p(0.1, 103).unwrap(), 0.315_70, 1e-4));
        // The interval of r = 0.1, n = 103: tanh(0.100335 ± 0.195996).
        let (lo, hi) = correlation_ci95(0.1, 103).unwrap();
        assert!(close(lo, (0.100_335f64 - 0.195_996).tanh(), 1e-5));
        assert!(close(hi, (0.100_335f64 + 0.195_996).tanh(), 1e-5));
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]).0, vec![3.5, 1.0, 3.5, 2.0]);
        // A monotone but non-linear relation has Spearman 1.
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let y = [1.0, 8.0, 27.0, 64.0, 125.0];
        assert!(close(spearman(&x, &y).unwrap().r, 1.0, 1e-12));
        // Welch: x = 1..5 (mean 3, var 2.5), y = 2,4,6,8,10 (mean 6, var 10):
        // se = √(0.5 + 2) = 1.5811, df = 2.5²/(0.25/4 + 4/4) = 5.882, t(0.975, 5.882) =
        // 2.45882 (the t density integrated numerically), half-width 3.88774.
        let d = mean_difference_ci95(&x, &[2.0, 4.0, 6.0, 8.0, 10.0]).unwrap();
        assert_eq!(d.difference, -3.0);
        assert!(close(d.hi - d.difference, 3.887_74, 1e-5), "{d:?}");
    }

    #[test]
    fn pearson_matches_published_examples() {
        // Age against glucose level, the worked example of "Statistics How To: Correlation
        // Coefficient": r = 0.5298; p from SciPy 1.17 `pearsonr`: 0.27964465700487195.
        let c = pearson(
            &[43.0, 21.0, 25.0, 42.0, 57.0, 59.0],
            &[99.0, 65.0, 79.0, 75.0, 87.0, 81.0],
        )
        .unwrap();
        assert!(close(c.r, 0.5298089018901743, 1e-12), "{c:?}");
        assert!(close(c.p, 0.27964465700487195, 1e-9), "{c:?}");
        // A strong correlation: SciPy 1.17 gives r = 0.9719076165935987, p = 2.6340020202633555e-06.
        let x: Vec<f64> = (1..=10).map(f64::from).collect();
        let c = pearson(&x, &[2.0, 4.0, 5.0, 4.0, 5.0, 7.0, 8.0, 9.0, 10.0, 12.0]).unwrap();
        assert!(
            close(c.r, 0.9719076165935987, 1e-12) && close(c.p, 2.6340020202633555e-06, 1e-7),
            "{c:?}"
        );
        let perfect = pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap();
        assert!(
            (perfect.r - 1.0).abs() < 1e-12 && perfect.p < 1e-6,
            "{perfect:?}"
        );
        assert!(
            pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]).is_none(),
            "a constant sample has no correlation"
        );
        assert!(pearson(&[1.0, 2.0], &[1.0, 2.0]).is_none());
        assert!(pearson(&[1.0, f64::NAN, 3.0], &[1.0, 2.0, 3.0]).is_none());
    }

    #[test]
    fn mann_whitney_matches_hand_counts_and_scipy() {
        // [1,2,3] against [4,5,6]: U = 0; of the C(6,3) = 20 equally likely arrangements one
        // gives U = 0 and one U = 9, so the exact two-sided p is 2/20.
        let m = mann_whitney(&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0]).unwrap();
        assert_eq!((m.u, m.method), (0.0, MannWhitneyMethod::Exact));
        assert!(close(m.p, 0.1, 1e-12));
        // Small samples without ties (exact): SciPy 1.17 gives U = 17, p = 0.1111111111111111.
        let m = mann_whitney(&[19.0, 22.0, 16.0, 29.0, 24.0], &[20.0, 11.0, 17.0, 12.0]).unwrap();
        assert_eq!((m.u, m.method), (17.0, MannWhitneyMethod::Exact));
        assert!(close(m.p, 0.1111111111111111, 1e-12), "{m:?}");
        // SciPy's documentation example (n = 9 each, ties): U = 58, p = 0.13291945818531892.
        let x = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30];
        #[allow(clippy::approx_constant)] // SciPy's data, not π
        let y = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29];
        let m = mann_whitney(&x, &y).unwrap();
        assert_eq!((m.u, m.method), (58.0, MannWhitneyMethod::Asymptotic));
        assert!(close(m.p, 0.13291945818531892, 1e-9), "{m:?}");
        // Ties across the samples force the approximation: SciPy 1.17 gives U = 20, p = 0.01466550458914202.
        let c = [1.0, 2.0, 2.0, 3.0, 4.0, 5.0, 5.0, 5.0, 6.0, 7.0];
        let d = [3.0, 3.0, 4.0, 6.0, 8.0, 8.0, 9.0, 9.0, 10.0, 10.0, 11.0];
        let m = mann_whitney(&c, &d).unwrap();
        assert_eq!((m.u, m.method), (20.0, MannWhitneyMethod::Asymptotic));
        assert!(close(m.p, 0.01466550458914202, 1e-9), "{m:?}");
        // All values equal: no evidence at all.
        assert_eq!(mann_whitney(&[500.0; 10], &[500.0; 10]).unwrap().p, 1.0);
        assert!(mann_whitney(&[], &[1.0]).is_none());
    }

    #[test]
    fn exact_u_distribution_sums_to_the_binomial_coefficient() {
        let c = u_counts(5, 4);
        assert_eq!(c.iter().sum::<f64>(), 126.0);
        assert_eq!(c.len(), 21);
        for u in 0..=20 {
            assert_eq!(c[u], c[20 - u], "symmetric");
        }
    }

    #[test]
    fn sign_test_matches_the_binomial_tails() {
        // 10 of 10 one way: 2 / 2^10; SciPy's binomtest(10, 10).pvalue = 0.001953125.
        assert!(close(sign_test(10, 0).unwrap(), 0.001953125, 1e-12));
        // 7 of 10: 2 · (1 + 10 + 45 + 120) / 1024 = 0.34375 (binomtest(7, 10)).
        assert!(close(sign_test(7, 3).unwrap(), 0.34375, 1e-12));
        assert_eq!(sign_test(5, 5).unwrap(), 1.0);
        // 25 of 30: 2 · (C(30,0) + .. + C(30,5)) / 2^30 = 0.00032491423189640045 (exact sum).
        assert!(close(
            sign_test(25, 5).unwrap(),
            0.00032491423189640045,
            1e-9
        ));
        assert!(sign_test(0, 0).is_none());
    }

    #[test]
    fn mean_ci_matches_the_t_interval() {
        // Wikipedia's standard-deviation example [2,4,4,4,5,5,7,9]: mean 5, sample sd
        // 2.138; 95% t interval from SciPy 1.17: (3.21251208176379, 6.787487918236209).
        let m = mean_ci95(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!(m.mean, 5.0);
        assert!(
            close(m.lo, 3.21251208176379, 1e-9) && close(m.hi, 6.787487918236209, 1e-9),
            "{m:?}"
        );
        assert_eq!(mean_ci95(&[3.0]).unwrap().lo, 3.0);
        assert!(mean_ci95(&[]).is_none());
    }
}
