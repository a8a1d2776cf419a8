//! Dynamic time warping (Giorgino 2009, R package `dtw`) with the symmetric step
//! pattern (`symmetric2`) and absolute-difference local cost, in linear memory.
//!
//! `dtw_distance` visits the cells in anti-diagonal order with SIMD lanes and gives the
//! very bits of the row-by-row `dtw_distance_rowwise` (the plain statement of the
//! recurrence, kept as its oracle).
//!
//! The cumulative cost is `g[i][j] = d(i,j) + min(g[i-1][j], g[i][j-1]) ` for the
//! horizontal and vertical moves and `g[i-1][j-1] + 2 d(i,j)` for the diagonal, with
//! `g[0][0] = d(0,0)`. The normalised distance is `g[n-1][m-1] / (n + m)`.

use crate::kernel::Isa;

/// The normalised DTW distance between two signals (`NaN` if either is empty).
pub fn dtw_normalized(x: &[f64], y: &[f64]) -> f64 {
    let (n, m) = (x.len(), y.len());
    if n == 0 || m == 0 {
        return f64::NAN;
    }
    dtw_distance(x, y) / (n + m) as f64
}

/// The unnormalised DTW distance (cumulative cost of the best warping path), computed
/// in anti-diagonal order with SIMD: the same value, bit for bit, as
/// [`dtw_distance_rowwise`], ten times faster and more on 10,001-point signals.
///
/// Why the bits agree: every cell is computed from the same three neighbours by the same
/// expression (`up.min(left).min(diag)`, `2.0 * d`, with a `min` that equals `f64::min`
/// on the NaN-free costs of finite signals; signals with a NaN or an infinity go to the
/// row-order oracle) as the row order; only the order in which cells are visited changes. Cells on one anti-diagonal
/// `i + j = k` depend only on the two previous anti-diagonals, so they are independent
/// and can be computed lane by lane; IEEE addition, subtraction, `abs` and `min` give the
/// same result in a vector lane as in a scalar register. Missing neighbours are
/// `+inf` in both orders (`inf + d = inf`, and `inf` never wins a `min` against a
/// finite value, nor changes an infinite one).
pub fn dtw_distance(x: &[f64], y: &[f64]) -> f64 {
    dtw_distance_with(Isa::detect(), x, y)
}

/// [`dtw_distance`] built for a chosen instruction set (for tests and measurements; all
/// give the same bits). An instruction set the CPU lacks falls back to the best it has,
/// as in the kernel.
pub fn dtw_distance_with(isa: Isa, x: &[f64], y: &[f64]) -> f64 {
    if x.is_empty() || y.is_empty() {
        return f64::INFINITY;
    }
    if !x.iter().chain(y).all(|v| v.is_finite()) {
        // NaN costs would make the order of `min` matter: keep the oracle's.
        return dtw_distance_rowwise(x, y);
    }
    #[cfg(target_arch = "x86_64")]
    {
        match if isa.available() { isa } else { Isa::detect() } {
            // SAFETY: the CPU has the features these builds are compiled for.
            Isa::Avx512 => return unsafe { antidiagonal_avx512(x, y) },
            Isa::Avx2 => return unsafe { antidiagonal_avx2(x, y) },
            Isa::Baseline => {}
        }
    }
    antidiagonal(x, y)
}

/// [`dtw_distance`] built for AVX-512.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn antidiagonal_avx512(x: &[f64], y: &[f64]) -> f64 {
    antidiagonal(x, y)
}

/// [`dtw_distance`] built for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn antidiagonal_avx2(x: &[f64], y: &[f64]) -> f64 {
    antidiagonal(x, y)
}

/// Rows of `x` per band: the band's three anti-diagonal buffers and its slices of the
/// signals stay in the L1 cache (5 × 2 KiB). Measured on 10,001-point signals (AVX-512
/// Xeon, `cargo bench --bench dtw`, other work on the machine): bands of 1,024 rows
/// 0.63 ns per cell, of 256 rows 0.47 ns.
const BAND: usize = 256;

/// `a.min(b)` for operands that are never NaN and never `-0.0`: one compare-and-select
/// (`minpd`) instead of `f64::min`'s NaN handling.
///
/// Every cost in [`antidiagonal`] is such a number when the signals are finite (checked by
/// [`dtw_distance_with`]): a local cost `|x - y|` is `+0.0`, positive or `+inf`, never NaN;
/// sums and doubles of such numbers stay so (`inf - inf` never occurs). For them, both
/// functions return the smaller operand, and either of two equal ones, which has the same bits.
#[inline(always)]
fn min(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// DTW over anti-diagonals, band by band.
///
/// The matrix is cut into bands of [`BAND`] rows of `x`; each band is swept in
/// anti-diagonal order from the last row of the band above (`above`, `+inf` for the first
/// band) and leaves its own last row for the band below. Inside a band, buffer entry
/// `r + 1` holds the cell of local row `r` on its anti-diagonal; entry 0 holds the cell of
/// the row just above the band (from `above`), and the entry just past each
/// anti-diagonal's last cell holds `+inf` (outside the matrix). Entries before an
/// anti-diagonal's first cell are stale but never read: once the first cell's row starts
/// to grow it grows by one per anti-diagonal.
#[inline(always)]
fn antidiagonal(x: &[f64], y: &[f64]) -> f64 {
    let (n, m) = (x.len(), y.len());
    // y reversed, so that cell (r, k - r) reads x[r] and yr[m - 1 - k + r]: both rise with r.
    let yr: Vec<f64> = y.iter().rev().copied().collect();
    let mut above = vec![f64::INFINITY; m];
    let mut below = vec![f64::INFINITY; m];
    let width = BAND.min(n);
    let (mut before, mut last, mut cur) = (
        vec![0.0; width + 1],
        vec![0.0; width + 1],
        vec![0.0; width + 1],
    );
    for i0 in (0..n).step_by(BAND) {
        let b = BAND.min(n - i0);
        let xb = &x[i0..i0 + b];
        // Anti-diagonals -2 and -1 of the band: nothing but the row above's cell (i0 - 1, 0).
        before.fill(f64::INFINITY);
        last.fill(f64::INFINITY);
        last[0] = above[0];
        for k in 0..b + m - 1 {
            let lo = k.saturating_sub(m - 1);
            let hi = k.min(b - 1);
            let len = hi + 1 - lo;
            let xs = &xb[lo..][..len];
            let ys = &yr[m - 1 + lo - k..][..len];
            let ups = &last[lo..][..len]; // cell (r - 1, j)
            let lefts = &last[lo + 1..][..len]; // cell (r, j - 1)
            let diags = &before[lo..][..len]; // cell (r - 1, j - 1)
            let out = &mut cur[lo + 1..][..len];
            for t in 0..len {
                let d = (xs[t] - ys[t]).abs();
                let up = ups[t] + d;
                let left = lefts[t] + d;
                let diag = diags[t] + 2.0 * d;
                out[t] = min(min(up, left), diag);
            }
            if i0 == 0 && k == 0 {
                cur[1] = (x[0] - y[0]).abs(); // the first cell has no predecessor
            }
            cur[0] = above.get(k + 1).copied().unwrap_or(f64::INFINITY);
            if hi + 2 <= b {
                cur[hi + 2] = f64::INFINITY;
            }
            if hi == b - 1 {
                below[k + 1 - b] = cur[b];
            }
            std::mem::swap(&mut before, &mut last);
            std::mem::swap(&mut last, &mut cur);
        }
        std::mem::swap(&mut above, &mut below);
    }
    above[m - 1]
}

/// The unnormalised DTW distance computed row by row in linear memory: the plain
/// statement of the recurrence, kept as the oracle [`dtw_distance`] is tested against.
pub fn dtw_distance_rowwise(x: &[f64], y: &[f64]) -> f64 {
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
                let diag = if i > 0 && j > 0 {
                    prev[j - 1] + 2.0 * d
                } else {
                    f64::INFINITY
                };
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
    fn antidiagonal_order_gives_the_row_order_s_bits() {
        let mut r = crate::rng::Rng::seed(11);
        let mut cases: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for _ in 0..300 {
            let n = 1 + r.below(70);
            let m = 1 + r.below(70);
            let x: Vec<f64> = (0..n).map(|_| r.normal()).collect();
            let y: Vec<f64> = (0..m).map(|_| r.normal()).collect();
            cases.push((x, y));
        }
        // Ties everywhere (small integers), wildly different magnitudes, overflow to inf.
        cases.push((
            (0..40).map(|i| (i % 3) as f64).collect(),
            (0..55).map(|i| (i % 2) as f64).collect(),
        ));
        cases.push((vec![1e300, -1e300, 3.0, 1e-300], vec![-1e308, 1e308, 0.0]));
        cases.push((vec![0.0; 17], vec![0.0; 9]));
        cases.push((vec![5.0], (0..33).map(f64::from).collect()));
        // Non-finite readings (the oracle's order decides where NaN costs meet `min`).
        cases.push((vec![1.0, f64::NAN, 2.0], vec![0.5, 1.5]));
        cases.push((
            vec![1.0, f64::INFINITY, 2.0],
            vec![f64::INFINITY, 1.5, -0.0],
        ));
        // Longer than one band, and one band plus a row.
        cases.push((
            (0..1500).map(|i| (i as f64 * 0.37).sin()).collect(),
            (0..700).map(|i| (i as f64 * 0.11).cos()).collect(),
        ));
        cases.push((
            (0..BAND + 1).map(|i| (i % 7) as f64).collect(),
            (0..BAND + 3).map(|i| (i % 5) as f64).collect(),
        ));
        for (x, y) in &cases {
            for (a, b) in [(x, y), (y, x)] {
                assert_eq!(
                    dtw_distance(a, b).to_bits(),
                    dtw_distance_rowwise(a, b).to_bits(),
                    "{} x {}",
                    a.len(),
                    b.len()
                );
            }
        }
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits_on_long_signals() {
        // Sensor-like signals: smooth, positive, with a spike, of unequal lengths.
        let x: Vec<f64> = (0..3001)
            .map(|i| {
                1.0 / (1.0 + (i as f64 * 0.01).sin().powi(2)) + if i == 1200 { 40.0 } else { 0.0 }
            })
            .collect();
        let y: Vec<f64> = (0..2500)
            .map(|i| 0.8 / (1.0 + (i as f64 * 0.013).cos().powi(2)))
            .collect();
        let want = dtw_distance_rowwise(&x, &y).to_bits();
        assert_eq!(antidiagonal(&x, &y).to_bits(), want);
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                assert_eq!(unsafe { antidiagonal_avx2(&x, &y) }.to_bits(), want);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                assert_eq!(unsafe { antidiagonal_avx512(&x, &y) }.to_bits(), want);
            }
        }
    }

    #[test]
    fn homeostasis_of_identical_signals_is_zero() {
        let s = vec![1.0, 2.0, 3.0];
        let signals = [
            [s.clone(), s.clone()],
            [s.clone(), s.clone()],
            [s.clone(), s.clone()],
            [s.clone(), s.clone()],
        ];
        assert_eq!(homeostasis_score(&signals), 0.0);
    }
}
