//! The simulator's sine/cosine pair: goodbody's own, within one ulp, lane-parallel, and
//! the same bits on every machine.
//!
//! Both the scalar reference ([`crate::sim`]) and the SIMD kernel use it — [`sin_cos`] is
//! exactly one lane of [`sin_cos_any`] — so the two engines agree bit for bit. The
//! platform's libm is not a fixed function: glibc 2.36 picks an FMA or an SSE2 variant of
//! `sin`/`cos` at load time, and the two differ on about 0.07% of arguments in [−60, 60]
//! (measured on this machine with `GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA`), which a
//! chaotic trajectory amplifies into a different outcome. [`Trig::Libm`] keeps the libm
//! path available as an explicit comparison.
//!
//! # Method
//!
//! *Range reduction* (Cody–Waite, three-part π/2): `k = round(a · 2/π)` is found with
//! the 1.5·2⁵² rounding trick, which also leaves `k mod 4` in the low bits of the sum.
//! `π/2` is split as `P1 + P2 + P2T` where `P1` and `P2` carry 33 significant bits,
//! so for `|k| < 2²⁰` the products `k·P1` and `k·P2` are exact, `a − k·P1` is exact
//! (Sterbenz), and an exact two-sum turns `(a − k·P1) − k·P2` into a head `r` and a
//! tail `r_lo`; the tail absorbs `k·P2T`. The reduced argument `r + r_lo` is then
//! accurate far below one ulp of `r` for every double with `|a| ≤ REDUCTION_LIMIT`.
//!
//! *Kernels*: the minimax polynomials of FreeBSD msun's `__kernel_sin` /
//! `__kernel_cos` on `[-π/4, π/4]` (relative error below 2⁻⁵⁸). The leading terms
//! are carried in double-double (`r²` and `S1·r³` split exactly with fused
//! multiply-adds, the rounding of `r²/2` folded back into the cosine), so that the
//! final addition's rounding dominates the error: the result is within one ulp of
//! the true value and agrees with glibc's nearly correctly rounded libm on all but a
//! fraction of a percent of arguments (measured in the tests).
//!
//! *Quadrant*: bit 0 of `k` swaps sine and cosine, bit 1 negates the sine, and
//! bit 1 of `k + 1` negates the cosine.
//!
//! Headings beyond `REDUCTION_LIMIT` (in practice: a robot spun up by a sensor on the
//! light) are reduced exactly per lane by the Payne–Hanek method of [`large`] and then go
//! through the same kernels; NaN and ±∞ give NaN.
//!
//! Only IEEE additions, multiplications and correctly rounded fused multiply-adds are
//! used, so the result is bit-identical on every instruction set.

pub mod julia;
mod large;

use crate::lanes::{F, M};

/// Largest `|a|` the vector reduction handles (well inside `|k| < 2²⁰`).
pub const REDUCTION_LIMIT: f64 = 5.0e5;

const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
const P1: f64 = 1.570_796_326_734_125_6; // first 33 bits of pi/2
const P2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
const P2T: f64 = 2.022_266_248_795_950_6e-21; // pi/2 - P1 - P2

const S1: f64 = -1.666_666_666_666_663_2e-1;
const S2: f64 = 8.333_333_333_322_49e-3;
const S3: f64 = -1.984_126_982_985_795e-4;
const S4: f64 = 2.755_731_370_707_006_8e-6;
const S5: f64 = -2.505_076_025_340_686_3e-8;
const S6: f64 = 1.589_690_995_211_55e-10;

const C1: f64 = 4.166_666_666_666_66e-2;
const C2: f64 = -1.388_888_888_887_411e-3;
const C3: f64 = 2.480_158_728_947_673e-5;
const C4: f64 = -2.755_731_435_139_066_3e-7;
const C5: f64 = 2.087_572_321_298_175e-9;
const C6: f64 = -1.135_964_755_778_819_5e-11;

/// Whether any lane needs the scalar fallback (`|a| > REDUCTION_LIMIT`, NaN or ±∞).
#[inline(always)]
pub fn needs_fallback<const N: usize>(a: F<N>) -> bool {
    let in_range: M<N> = a.abs().lt(F::splat(REDUCTION_LIMIT + f64::MIN_POSITIVE));
    !in_range.0.iter().all(|&m| m != 0)
}

/// The reduced argument of every lane: `a = k·π/2 + r + lo` with `|r| ≲ π/4`, and the
/// low bits of `k`, for `|a| ≤ REDUCTION_LIMIT` (other lanes get garbage).
#[inline(always)]
fn reduce<const N: usize>(a: F<N>) -> (F<N>, F<N>, [u64; N]) {
    let t = a * FRAC_2_PI + MAGIC;
    let k = t - MAGIC;
    let quadrant = t.to_bits();
    // Exact: k*P1 and k*P2 have at most 53 significant bits; Sterbenz for the difference.
    let r1 = a - k * P1;
    let w = k * P2;
    // Two-sum of r1 and -w: r + err == r1 - w exactly.
    let r = r1 - w;
    let bb = r - r1;
    let err = (r1 - (r - bb)) + (-w - bb);
    let lo = err - k * P2T;
    (r, lo, quadrant)
}

/// `(sin, cos)` of `k·π/2 + r + lo` per lane, `quadrant` holding the low bits of `k`.
#[inline(always)]
fn evaluate<const N: usize>(r: F<N>, lo: F<N>, quadrant: [u64; N]) -> (F<N>, F<N>) {
    let f = |c: f64| F::<N>::splat(c);
    // z = r² as an unevaluated sum z + zl (exact, by fused multiply-add).
    let z = r * r;
    let zl = r.mul_add(r, -z);
    let z2 = z * z;
    let hz = z * 0.5;

    // sin(r + lo) = r + S1·r³ + r⁵·P(z) + lo·(1 − z/2): the leading correction S1·r³
    // is carried in double-double so that only the final addition rounds noticeably.
    let sp = (f(S3) + z * S4) * z + S2 + z * z2 * (f(S5) + z * S6);
    let c3 = z * r;
    let c3l = z.mul_add(r, -c3) + zl * r;
    let t = c3 * S1;
    let tl = c3.mul_add(f(S1), -t) + c3l * S1;
    let head = r + t;
    let head_err = (r - head) + t;
    // sin r has the sign of r on [-π/4, π/4] (this also keeps sin(−0) = −0).
    let sin_r = (head + (head_err + (tl + (c3 * z * sp + (lo - lo * hz)))))
        .abs()
        .flip_sign(r.to_bits());

    // cos(r + lo) = 1 − z/2 + z²·C(z) − r·lo, with the rounding error of z/2 folded in.
    let cp = z * ((f(C2) + z * C3) * z + C1) + z2 * z2 * ((f(C5) + z * C6) * z + C4);
    let wc = f(1.0) - hz;
    let cos_r = wc + ((((f(1.0) - wc) - hz) - zl * 0.5) + (z * cp - r * lo));

    let mut swap = [0u64; N];
    let mut sin_sign = [0u64; N];
    let mut cos_sign = [0u64; N];
    for i in 0..N {
        swap[i] = if quadrant[i] & 1 != 0 { u64::MAX } else { 0 };
        sin_sign[i] = (quadrant[i] & 2) << 62;
        cos_sign[i] = (quadrant[i].wrapping_add(1) & 2) << 62;
    }
    let swap = M(swap);
    let sin = swap.select(cos_r, sin_r).flip_sign(sin_sign);
    let cos = swap.select(sin_r, cos_r).flip_sign(cos_sign);
    (sin, cos)
}

/// Which sine/cosine a simulation uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Trig {
    /// goodbody's own ([`sin_cos`]): the default, identical on every machine.
    #[default]
    Goodbody,
    /// The platform's libm (`f64::sin_cos`), for comparison.
    Libm,
}

impl Trig {
    /// `(sin a, cos a)` by this implementation.
    #[inline(always)]
    pub fn sin_cos(self, a: f64) -> (f64, f64) {
        match self {
            Trig::Goodbody => sin_cos(a),
            Trig::Libm => a.sin_cos(),
        }
    }
}

/// `(sin a, cos a)` for one argument: the very operations of one lane of [`sin_cos_any`].
/// On CPUs with FMA the fused multiply-adds are the instruction rather than libm's `fma`
/// (both are exact, so the bits are the same).
#[inline]
pub fn sin_cos(a: f64) -> (f64, f64) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has just been found to support FMA.
        return unsafe { sin_cos_fma(a) };
    }
    one_lane(a)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn sin_cos_fma(a: f64) -> (f64, f64) {
    one_lane(a)
}

#[inline(always)]
fn one_lane(a: f64) -> (f64, f64) {
    let (s, c) = sin_cos_any(F::<1>([a]));
    (s.0[0], c.0[0])
}

/// `(sin a, cos a)` per lane for any `a`: the Cody–Waite reduction, with the exact
/// large-argument reduction for lanes beyond `REDUCTION_LIMIT` and NaN for NaN and ±∞.
#[inline(always)]
pub fn sin_cos_any<const N: usize>(a: F<N>) -> (F<N>, F<N>) {
    let (mut r, mut lo, mut quadrant) = reduce(a);
    if needs_fallback(a) {
        for i in 0..N {
            let x = a.0[i];
            // Negated so that NaN and ±∞ take the fallback too.
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            if !(x.abs() <= REDUCTION_LIMIT) {
                (r.0[i], lo.0[i], quadrant[i]) = if x.is_finite() {
                    large::reduce(x)
                } else {
                    (f64::NAN, f64::NAN, 0)
                };
            }
        }
    }
    evaluate(r, lo, quadrant)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Units in the last place between two doubles (`u64::MAX` across a sign change);
    /// shared with `julia.rs`'s tests.
    pub(super) fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        let (x, y) = (a.to_bits() as i64, b.to_bits() as i64);
        if (x < 0) != (y < 0) {
            return u64::MAX;
        }
        x.abs_diff(y)
    }

    fn check_range(lo: f64, hi: f64, n: usize, seed: u64) -> (u64, usize) {
        let mut rng = Rng::seed(seed);
        let (mut worst, mut differ) = (0, 0);
        for _ in 0..n / 4 {
            let a = F::<4>([0; 4].map(|_| lo + (hi - lo) * rng.uniform()));
            let (s, c) = sin_cos_any(a);
            for i in 0..4 {
                let (rs, rc) = a.0[i].sin_cos();
                for (x, y) in [(s.0[i], rs), (c.0[i], rc)] {
                    let u = ulps(x, y);
                    worst = worst.max(u);
                    differ += (u != 0) as usize;
                }
            }
        }
        (worst, differ)
    }

    #[test]
    fn within_one_ulp_of_libm_over_the_heading_range() {
        for (lo, hi, seed) in [
            (-1.0, 1.0, 1),
            (-10.0, 10.0, 2),
            (-1e3, 1e3, 3),
            (-REDUCTION_LIMIT, REDUCTION_LIMIT, 4),
        ] {
            let (worst, differ) = check_range(lo, hi, 400_000, seed);
            assert!(worst <= 1, "[{lo}, {hi}]: worst {worst} ulp");
            // Both are within an ulp; they disagree only near rounding midpoints.
            eprintln!(
                "[{lo}, {hi}]: worst {worst} ulp, {differ} of 800000 values differ from libm"
            );
            assert!(
                differ < 800_000 * 5 / 100,
                "[{lo}, {hi}]: {differ} of 800000 values differ"
            );
        }
    }

    #[test]
    fn large_arguments_are_reduced_exactly() {
        // Log-uniform magnitudes from the reduction limit to the largest doubles: within
        // one ulp of glibc, whose reduction is exact too.
        let mut rng = Rng::seed(9);
        let (mut worst, mut differ, n) = (0, 0, 100_000);
        for _ in 0..n {
            let mag = (REDUCTION_LIMIT.ln()
                + (f64::MAX.ln() - REDUCTION_LIMIT.ln()) * rng.uniform())
            .exp();
            let a = if rng.uniform() < 0.5 { -mag } else { mag };
            let (s, c) = sin_cos_any(F::<1>([a]));
            let (rs, rc) = a.sin_cos();
            for u in [ulps(s.0[0], rs), ulps(c.0[0], rc)] {
                worst = worst.max(u);
                differ += (u != 0) as usize;
            }
        }
        eprintln!(
            "large arguments: worst {worst} ulp, {differ} of {} values differ from libm",
            2 * n
        );
        assert!(worst <= 1, "worst {worst} ulp");
        assert!(differ < 2 * n * 5 / 100, "{differ} differ");
        // The largest finite values and the powers of two are exact cases worth pinning.
        for a in [f64::MAX, -f64::MAX, 2f64.powi(1000), 2f64.powi(60), 1e22] {
            let (s, c) = sin_cos(a);
            let (rs, rc) = a.sin_cos();
            assert!(
                ulps(s, rs) <= 1 && ulps(c, rc) <= 1,
                "{a}: {s} {c} vs {rs} {rc}"
            );
        }
    }

    #[test]
    fn the_fma_instruction_and_libm_fma_give_the_same_bits() {
        let mut rng = Rng::seed(6);
        for _ in 0..100_000 {
            let a = (rng.uniform() - 0.5) * 2e6;
            let (s, c) = one_lane(a);
            let (fs, fc) = sin_cos(a);
            assert_eq!(
                (s.to_bits(), c.to_bits()),
                (fs.to_bits(), fc.to_bits()),
                "{a}"
            );
        }
    }

    #[test]
    fn the_scalar_function_is_one_lane() {
        let mut rng = Rng::seed(4);
        for _ in 0..10_000 {
            let a = F::<8>([0; 8].map(|_| (rng.uniform() - 0.5) * 200.0));
            let (s, c) = sin_cos_any(a);
            for i in 0..8 {
                let (si, ci) = sin_cos(a.0[i]);
                assert_eq!(
                    (si.to_bits(), ci.to_bits()),
                    (s.0[i].to_bits(), c.0[i].to_bits())
                );
            }
        }
    }

    #[test]
    fn special_values() {
        let a = F::<4>([0.0, -0.0, f64::NAN, f64::INFINITY]);
        let (s, c) = sin_cos_any(a);
        assert_eq!(s.0[0].to_bits(), 0.0f64.to_bits());
        assert_eq!(c.0[0], 1.0);
        assert_eq!(s.0[1].to_bits(), (-0.0f64).to_bits());
        assert!(s.0[2].is_nan() && c.0[2].is_nan() && s.0[3].is_nan() && c.0[3].is_nan());
        let big = F::<4>([1e7, -3e9, 1e300, REDUCTION_LIMIT]);
        let (s, c) = sin_cos_any(big);
        for i in 0..3 {
            let (rs, rc) = big.0[i].sin_cos();
            assert!(
                ulps(s.0[i], rs) <= 1 && ulps(c.0[i], rc) <= 1,
                "{}",
                big.0[i]
            );
        }
        let (rs, rc) = REDUCTION_LIMIT.sin_cos();
        assert!(ulps(s.0[3], rs) <= 1 && ulps(c.0[3], rc) <= 1);
    }

    #[test]
    fn near_multiples_of_half_pi() {
        for k in [1i64, 2, 3, 4, 7, 100, 1000, 31_415, 318_000] {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            for d in [-3i64, -1, 0, 1, 3] {
                let a = f64::from_bits((x.to_bits() as i64 + d) as u64);
                let (s, c) = sin_cos_any(F::<4>([a; 4]));
                let (rs, rc) = a.sin_cos();
                assert!(ulps(s.0[0], rs) <= 1, "sin({a}) = {} vs {rs}", s.0[0]);
                assert!(ulps(c.0[0], rc) <= 1, "cos({a}) = {} vs {rc}", c.0[0]);
            }
        }
    }
}
