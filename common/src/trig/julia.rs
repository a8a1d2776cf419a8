//! Julia's own sine and cosine, operation for operation: the functions the paper's
//! reference code called (`sin`, `cos` of Julia's `Base.Math`, `base/special/trig.jl`
//! and `base/special/rem_pio2.jl`, themselves a port of FreeBSD msun's `k_sin.c`,
//! `k_cos.c` and `e_rem_pio2.c`), written here from that published algorithm and its
//! coefficients for the `julia-order` engine ([`crate::julia_order`]).
//!
//! What makes them Julia's rather than another msun port:
//! - `|x| < π/4` is tested as `abs(x) < Float64(π)/4`; below `√eps` the sine returns `x`
//!   and below `√(eps/2)` the cosine returns `1.0`; other small arguments go to the
//!   *one-double* kernels (`y + y³·(S1 + y²·r)`), reduced ones to the *double-double*
//!   kernels (`y.hi − ((y²·(y.lo/2 − y³·r) − y.lo) − y³·S1)`), which round differently;
//! - every `@horner` is a chain of `muladd`, which Julia compiles to a fused multiply-add
//!   on the CPUs with FMA the reference ran on: fused here (one rounding);
//! - the reduction picks Cody–Waite with two constants for `|x| ≲ 9π/4` (the multiple
//!   fixed by the magnitude), the three-stage scheme of `cody_waite_ext_pio2` near
//!   multiples of π/2 and up to `2²⁰·π/2`, and Julia's integer Payne–Hanek beyond;
//! - Julia 1.7 and later write the reduction's `x − fn·c` as `muladd(−fn, c, x)`; earlier
//!   versions (those of the reference's Flux 0.11 era) did not. [`sin`] and [`cos`] take
//!   that choice as `fused_reduction`.
//!
//! `sin(±∞)` throws in Julia; here it is NaN, which ends a trajectory just the same.

// The coefficients are written with the digits Julia's source gives them, so that each
// can be checked against it; they round to the same doubles as clippy's shorter forms.
#![allow(clippy::excessive_precision)]

/// `Float64(π)/4`, Julia's `T(pi)/4`.
const PI_4: f64 = std::f64::consts::PI / 4.0;
/// `sqrt(eps(Float64))` = 2⁻²⁶.
const SQRT_EPS: f64 = 1.490_116_119_384_765_6e-8;
/// `sqrt(eps(Float64) / 2)`.
const SQRT_HALF_EPS: f64 = 1.053_671_212_772_350_9e-8;

const DS1: f64 = -1.666_666_666_666_663_243_48e-1;
const DS2: f64 = 8.333_333_333_322_489_461_24e-3;
const DS3: f64 = -1.984_126_982_985_794_931_34e-4;
const DS4: f64 = 2.755_731_370_707_006_767_89e-6;
const DS5: f64 = -2.505_076_025_340_686_341_95e-8;
const DS6: f64 = 1.589_690_995_211_550_102_21e-10;

const DC1: f64 = 4.166_666_666_666_660_190_37e-2;
const DC2: f64 = -1.388_888_888_887_410_957_49e-3;
const DC3: f64 = 2.480_158_728_947_672_941_78e-5;
const DC4: f64 = -2.755_731_435_139_066_330_35e-7;
const DC5: f64 = 2.087_572_321_298_174_827_90e-9;
const DC6: f64 = -1.135_964_755_778_819_482_65e-11;

// The Cody–Waite pieces of π/2 (fdlibm's pio2_1, pio2_1t, ...).
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
const PIO2_2T: f64 = 2.022_266_248_795_950_631_54e-21;
const PIO2_3: f64 = 2.022_266_248_711_166_455_80e-21;
const PIO2_3T: f64 = 8.478_427_660_368_899_569_97e-32;

/// The bits of 1/(2π), 64 per word (Julia's `INV_2PI`).
const INV_2PI: [u64; 19] = [
    0x28be_60db_9391_054a,
    0x7f09_d5f4_7d4d_3770,
    0x36d8_a566_4f10_e410,
    0x7f94_58ea_f7ae_f158,
    0x6dc9_1b8e_9093_74b8,
    0x0192_4bba_8274_6487,
    0x3f87_7ac7_2c4a_69cf,
    0xba20_8d7d_4bae_d121,
    0x3a67_1c09_ad17_df90,
    0x4e64_758e_60d4_ce7d,
    0x2721_17e2_ef7e_4a0e,
    0xc7fe_25ff_f781_6603,
    0xfbcb_c462_d682_9b47,
    0xdb4d_9fb3_c9f2_c26d,
    0xd3d1_8fd9_a797_fa8b,
    0x5d49_eeb1_faf9_7c5e,
    0xcf41_ce7d_e294_a4ba,
    0x9afe_d7ec_47e3_5742,
    0x1580_cc11_bf1e_daea,
];

/// An unevaluated sum `hi + lo` (Julia's `DoubleFloat64`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dd {
    /// The leading part.
    pub hi: f64,
    /// The trailing part.
    pub lo: f64,
}

/// `@horner(t, c1, c2)`: `muladd(t, c2, c1)`.
#[inline(always)]
fn horner2(t: f64, c1: f64, c2: f64) -> f64 {
    t.mul_add(c2, c1)
}

/// `@horner(t, c1, c2, c3)`: `muladd(t, muladd(t, c3, c2), c1)`.
#[inline(always)]
fn horner3(t: f64, c1: f64, c2: f64, c3: f64) -> f64 {
    t.mul_add(t.mul_add(c3, c2), c1)
}

/// `muladd(a, b, c)` fused or as a product and a sum.
#[inline(always)]
fn muladd(fused: bool, a: f64, b: f64, c: f64) -> f64 {
    if fused {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// The sine kernel on one double, `|y| < π/4`.
#[inline(always)]
fn sin_kernel(y: f64) -> f64 {
    let y2 = y * y;
    let y4 = y2 * y2;
    let r = horner3(y2, DS2, DS3, DS4) + y2 * y4 * horner2(y2, DS5, DS6);
    let y3 = y2 * y;
    y + y3 * (DS1 + y2 * r)
}

/// The sine kernel on a reduced argument `hi + lo`.
#[inline(always)]
fn sin_kernel_dd(hi: f64, lo: f64) -> f64 {
    let y2 = hi * hi;
    let y4 = y2 * y2;
    let r = horner3(y2, DS2, DS3, DS4) + y2 * y4 * horner2(y2, DS5, DS6);
    let y3 = y2 * hi;
    hi - ((y2 * (0.5 * lo - y3 * r) - lo) - y3 * DS1)
}

/// The cosine kernel on one double, `|y| < π/4`.
#[inline(always)]
fn cos_kernel(y: f64) -> f64 {
    let y2 = y * y;
    let y4 = y2 * y2;
    let r = y2 * horner3(y2, DC1, DC2, DC3) + y4 * y4 * horner3(y2, DC4, DC5, DC6);
    let half_y2 = 0.5 * y2;
    let w = 1.0 - half_y2;
    w + (((1.0 - w) - half_y2) + (y2 * r))
}

/// The cosine kernel on a reduced argument `hi + lo`.
#[inline(always)]
fn cos_kernel_dd(hi: f64, lo: f64) -> f64 {
    let y2 = hi * hi;
    let y4 = y2 * y2;
    let r = y2 * horner3(y2, DC1, DC2, DC3) + y4 * y4 * horner3(y2, DC4, DC5, DC6);
    let half_y2 = 0.5 * y2;
    let w = 1.0 - half_y2;
    w + (((1.0 - w) - half_y2) + (y2 * r - hi * lo))
}

/// The high word of `|x|`.
#[inline(always)]
fn poshighword(x: f64) -> u32 {
    ((x.to_bits() >> 32) as u32) & 0x7fff_ffff
}

/// The biased exponent bits of `x`'s high word (`(highword(x) >> 20) & 0x7ff`).
#[inline(always)]
fn exponent_bits(x: f64) -> u32 {
    (((x.to_bits() >> 32) as u32) >> 20) & 0x7ff
}

/// Which reduction `rem_pio2_kernel` takes for `|x| ≥ π/4`, from its high word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    /// Cody–Waite with two constants and this multiple of π/2 (the sign comes from `x`).
    TwoConstant(u8),
    /// The three-stage Cody–Waite scheme.
    Extended,
    /// Payne–Hanek (and NaN, ±∞).
    PayneHanek,
}

#[inline(always)]
fn path(xhp: u32) -> Path {
    if xhp <= 0x400f_6a7a {
        if (xhp & 0xfffff) == 0x921fb {
            Path::Extended
        } else if xhp <= 0x4002_d97c {
            Path::TwoConstant(1)
        } else {
            Path::TwoConstant(2)
        }
    } else if xhp <= 0x401c_463b {
        if xhp <= 0x4015_fdbc {
            if xhp == 0x4012_d97c {
                Path::Extended
            } else {
                Path::TwoConstant(3)
            }
        } else if xhp == 0x4019_21fb {
            Path::Extended
        } else {
            Path::TwoConstant(4)
        }
    } else if xhp < 0x4139_21fb {
        Path::Extended
    } else {
        Path::PayneHanek
    }
}

/// `x − f·π/2` for a small fixed multiple `f` (`cody_waite_2c_pio2`): `(y1, y2)`.
#[inline(always)]
fn cody_waite_2c(x: f64, f: f64, fused: bool) -> (f64, f64) {
    let z = muladd(fused, -f, PIO2_1, x);
    let y1 = muladd(fused, -f, PIO2_1T, z);
    let y2 = muladd(fused, -f, PIO2_1T, z - y1);
    (y1, y2)
}

/// The first stage of `cody_waite_ext_pio2`: `(r, w, y1)`.
#[inline(always)]
fn ext_first(x: f64, f: f64, fused: bool) -> (f64, f64, f64) {
    let r = muladd(fused, -f, PIO2_1, x);
    let w = f * PIO2_1T;
    (r, w, r - w)
}

/// A further stage of `cody_waite_ext_pio2` with the next pieces `(p, pt)` of π/2.
#[inline(always)]
fn ext_next(t: f64, f: f64, p: f64, pt: f64, fused: bool) -> (f64, f64, f64) {
    let w = f * p;
    let r = t - w;
    let w = muladd(fused, f, pt, -((t - r) - w));
    (r, w, r - w)
}

/// `x·(2/π)` rounded to an integer, as `round(x*(2/pi))`.
#[inline(always)]
fn multiple(x: f64) -> f64 {
    (x * (2.0 / std::f64::consts::PI)).round_ties_even()
}

/// The three-stage Cody–Waite reduction (`cody_waite_ext_pio2`).
#[inline(always)]
fn cody_waite_ext(x: f64, xhp: u32, fused: bool) -> (i64, Dd) {
    let f = multiple(x);
    let j = xhp >> 20;
    let (mut r, mut w, mut y1) = ext_first(x, f, fused);
    if j.wrapping_sub(exponent_bits(y1)) > 16 {
        (r, w, y1) = ext_next(r, f, PIO2_2, PIO2_2T, fused);
        if j.wrapping_sub(exponent_bits(y1)) > 49 {
            (r, w, y1) = ext_next(r, f, PIO2_3, PIO2_3T, fused);
        }
    }
    let y2 = (r - y1) - w;
    (f as i64, Dd { hi: y1, lo: y2 })
}

/// `x >> s` as Julia computes it: a negative `s` shifts left; 128 or more gives 0.
#[inline(always)]
fn shr(x: u128, s: i64) -> u128 {
    if s >= 0 {
        x.checked_shr(s as u32).unwrap_or(0)
    } else {
        x.checked_shl((-s) as u32).unwrap_or(0)
    }
}

/// `x << s` as Julia computes it.
#[inline(always)]
fn shl(x: u128, s: i64) -> u128 {
    shr(x, -s)
}

/// `(z1, z2)` with `z1 + z2 == f / 2¹²⁸` and 27 trailing zeros in `z1`'s significand
/// (Julia's `fromfraction`).
fn fromfraction(f: i128) -> (f64, f64) {
    if f == 0 {
        return (0.0, 0.0);
    }
    let s = ((f < 0) as u64) << 63;
    let x = f.unsigned_abs();
    let n1 = 128 - x.leading_zeros() as i64;
    let m1 = (shr(x, n1 - 26) as u64) << 27;
    let d1 = ((n1 - 128 + 1021) as u64) << 52;
    let z1 = f64::from_bits(s | d1.wrapping_add(m1));
    let x2 = x.wrapping_sub(shl(m1 as u128, n1 - 53));
    if x2 == 0 {
        return (z1, 0.0);
    }
    let n2 = 128 - x2.leading_zeros() as i64;
    let m2 = shr(x2, n2 - 53) as u64;
    let d2 = ((n2 - 128 + 1021) as u64) << 52;
    let z2 = f64::from_bits(s | d2.wrapping_add(m2));
    (z1, z2)
}

/// Julia's Payne–Hanek reduction for `|x| ≥ 2²⁰·π/2` (finite).
fn paynehanek(x: f64) -> (i64, Dd) {
    let u = x.to_bits();
    let big_x = (u & 0x000f_ffff_ffff_ffff) | (1 << 52);
    let k = ((u & 0x7ff0_0000_0000_0000) >> 52) as i64 - 1023 - 52;
    let idx = k >> 6;
    let shift = k - (idx << 6);
    let t = |i: i64| INV_2PI[i as usize];
    let (a1, a2, a3) = if shift == 0 {
        (t(idx), t(idx + 1), t(idx + 2))
    } else {
        let s = shift as u32;
        (
            (if idx < 0 { 0 } else { t(idx) << s }) | (t(idx + 1) >> (64 - s)),
            (t(idx + 1) << s) | (t(idx + 2) >> (64 - s)),
            (t(idx + 2) << s) | (t(idx + 3) >> (64 - s)),
        )
    };
    let w1 = (big_x.wrapping_mul(a1) as u128) << 64;
    let w2 = big_x as u128 * a2 as u128;
    let w3 = (big_x as u128 * a3 as u128) >> 64;
    let mut w = w1.wrapping_add(w2).wrapping_add(w3);
    if x.is_sign_negative() {
        w = w.wrapping_neg();
    }
    let q = (((w >> 125) as i64) + 1) >> 1;
    let f = (w << 2) as i128;
    let (z_hi, z_lo) = fromfraction(f);
    // Julia's literal 1.5707963267948966.
    const PIO2: f64 = std::f64::consts::FRAC_PI_2;
    const PIO2_HI: f64 = 1.570_796_340_703_964_2;
    const PIO2_LO: f64 = -1.390_906_761_416_711_6e-8;
    let y_hi = (z_hi + z_lo) * PIO2;
    let y_lo = (((z_hi * PIO2_HI - y_hi) + z_hi * PIO2_LO) + z_lo * PIO2_HI) + z_lo * PIO2_LO;
    (q, Dd { hi: y_hi, lo: y_lo })
}

/// `x` modulo π/2 and the multiple's low bits, for `|x| ≥ π/4` (`rem_pio2_kernel`).
#[inline(always)]
fn rem_pio2(x: f64, fused: bool) -> (i64, Dd) {
    let xhp = poshighword(x);
    match path(xhp) {
        Path::TwoConstant(m) => {
            let n = if x > 0.0 { m as i64 } else { -(m as i64) };
            let (hi, lo) = cody_waite_2c(x, n as f64, fused);
            (n, Dd { hi, lo })
        }
        Path::Extended => cody_waite_ext(x, xhp, fused),
        Path::PayneHanek => paynehanek(x),
    }
}

/// Julia's `sin(x)`; `fused_reduction` as the module explains.
#[inline(always)]
pub fn sin(x: f64, fused_reduction: bool) -> f64 {
    let absx = x.abs();
    if absx < PI_4 {
        if absx < SQRT_EPS {
            return x;
        }
        return sin_kernel(x);
    } else if !x.is_finite() {
        return f64::NAN;
    }
    let (n, y) = rem_pio2(x, fused_reduction);
    match n & 3 {
        0 => sin_kernel_dd(y.hi, y.lo),
        1 => cos_kernel_dd(y.hi, y.lo),
        2 => -sin_kernel_dd(y.hi, y.lo),
        _ => -cos_kernel_dd(y.hi, y.lo),
    }
}

/// Julia's `cos(x)`; `fused_reduction` as the module explains.
#[inline(always)]
pub fn cos(x: f64, fused_reduction: bool) -> f64 {
    let absx = x.abs();
    if absx < PI_4 {
        if absx < SQRT_HALF_EPS {
            return 1.0;
        }
        return cos_kernel(x);
    } else if !x.is_finite() {
        return f64::NAN;
    }
    let (n, y) = rem_pio2(x, fused_reduction);
    match n & 3 {
        0 => cos_kernel_dd(y.hi, y.lo),
        1 => -sin_kernel_dd(y.hi, y.lo),
        2 => -cos_kernel_dd(y.hi, y.lo),
        _ => sin_kernel_dd(y.hi, y.lo),
    }
}

/// The reduction as Julia computes it (exposed for tests).
pub fn reduce(x: f64, fused_reduction: bool) -> (i64, Dd) {
    rem_pio2(x, fused_reduction)
}

/// `(sin x, cos x)`, each bit for bit Julia's `sin(x)` and `cos(x)`, from one reduction
/// (both functions reduce `x` the same way).
#[inline(always)]
pub fn sin_cos(x: f64, fused_reduction: bool) -> (f64, f64) {
    let absx = x.abs();
    if absx < PI_4 {
        let s = if absx < SQRT_EPS { x } else { sin_kernel(x) };
        let c = if absx < SQRT_HALF_EPS {
            1.0
        } else {
            cos_kernel(x)
        };
        return (s, c);
    } else if !x.is_finite() {
        return (f64::NAN, f64::NAN);
    }
    let (n, y) = rem_pio2(x, fused_reduction);
    let (s, c) = (sin_kernel_dd(y.hi, y.lo), cos_kernel_dd(y.hi, y.lo));
    match n & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::trig::tests::ulps;

    #[test]
    fn the_constants_are_julias() {
        // Julia evaluates `2/pi` as 2.0 / Float64(π): the correctly rounded 2/π here.
        assert_eq!(2.0 / std::f64::consts::PI, std::f64::consts::FRAC_2_PI);
        assert_eq!(SQRT_EPS, f64::EPSILON.sqrt());
        assert_eq!(SQRT_HALF_EPS, (f64::EPSILON / 2.0).sqrt());
        assert_eq!(PI_4, std::f64::consts::FRAC_PI_4);
        // msun's coefficients, the same doubles goodbody's own sine uses.
        assert_eq!(DS1, -1.666_666_666_666_663_2e-1);
        assert_eq!(DC6, -1.135_964_755_778_819_5e-11);
    }

    #[test]
    fn within_one_ulp_of_libm_on_headings_both_reduction_forms() {
        let mut rng = Rng::seed(11);
        for (lo, hi) in [(-1.0, 1.0), (-10.0, 10.0), (-1e3, 1e3), (-1e6, 1e6)] {
            for fused in [false, true] {
                let (mut worst, mut differ) = (0, 0);
                for _ in 0..200_000 {
                    let a = lo + (hi - lo) * rng.uniform();
                    let (rs, rc) = a.sin_cos();
                    for u in [ulps(sin(a, fused), rs), ulps(cos(a, fused), rc)] {
                        worst = worst.max(u);
                        differ += (u != 0) as usize;
                    }
                }
                assert!(worst <= 1, "[{lo}, {hi}] fused {fused}: worst {worst} ulp");
                // msun kernels are not correctly rounded: a few percent differ by one ulp.
                eprintln!("[{lo}, {hi}] fused {fused}: {differ} of 400000 differ from libm");
                assert!(differ < 400_000 / 10, "[{lo}, {hi}]: {differ} differ");
            }
        }
    }

    #[test]
    fn huge_arguments_take_payne_hanek_and_stay_within_one_ulp() {
        let mut rng = Rng::seed(12);
        for _ in 0..50_000 {
            let mag = (1.7e6f64.ln() + (f64::MAX.ln() - 1.7e6f64.ln()) * rng.uniform()).exp();
            let a = if rng.uniform() < 0.5 { -mag } else { mag };
            let (rs, rc) = a.sin_cos();
            assert!(ulps(sin(a, true), rs) <= 1, "sin({a})");
            assert!(ulps(cos(a, true), rc) <= 1, "cos({a})");
        }
        for a in [
            f64::MAX,
            -f64::MAX,
            2f64.powi(1000),
            1e22,
            2f64.powi(21) * 1.6,
        ] {
            let (rs, rc) = a.sin_cos();
            assert!(
                ulps(sin(a, false), rs) <= 1 && ulps(cos(a, false), rc) <= 1,
                "{a}"
            );
        }
    }

    #[test]
    fn near_multiples_of_half_pi_the_extended_reduction_keeps_the_remainder() {
        // The remainder of a double next to k·π/2 is tiny; the extended scheme must keep
        // its leading bits (a two-constant reduction would lose them all).
        for k in [1i64, 2, 3, 4, 5, 100, 31_415, 300_000] {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            for d in [-2i64, -1, 0, 1, 2] {
                let a = f64::from_bits((x.to_bits() as i64 + d) as u64);
                let (n, y) = reduce(a, true);
                // goodbody's own reduction is accurate far below an ulp of the remainder.
                let (r, lo, quadrant) = crate::trig::reduce(crate::lanes::F::<1>([a]));
                assert_eq!(n & 3, (quadrant[0] & 3) as i64, "{a}");
                let err = ((y.hi - r.0[0]) + (y.lo - lo.0[0])).abs();
                assert!(
                    err <= r.0[0].abs() * 2f64.powi(-60),
                    "{a}: {y:?} vs {} {}",
                    r.0[0],
                    lo.0[0]
                );
                let (s, c) = a.sin_cos();
                assert!(
                    ulps(sin(a, true), s) <= 1 && ulps(cos(a, true), c) <= 1,
                    "{a}"
                );
            }
        }
    }

    #[test]
    fn small_arguments_follow_julias_shortcuts() {
        for a in [0.0, -0.0, 1e-9, -1.4e-8, 1e-300] {
            assert_eq!(sin(a, true).to_bits(), a.to_bits(), "sin({a}) is {a}");
        }
        assert_eq!(cos(1.0e-8, true), 1.0);
        assert_eq!(cos(-1.05e-8, true), 1.0);
        assert!(sin(f64::NAN, true).is_nan() && cos(f64::INFINITY, true).is_nan());
        // Below π/4 the one-double kernel, above it the reduced double-double one.
        let just_below = f64::from_bits(PI_4.to_bits() - 1);
        assert_eq!(sin(just_below, true), sin_kernel(just_below));
        // π/4 itself is reduced: the extended scheme with no multiple (round0.5 is 0).
        let (n, y) = reduce(PI_4, true);
        assert_eq!((n, y), (0, Dd { hi: PI_4, lo: 0.0 }));
        assert_eq!(cos(PI_4, true), cos_kernel_dd(y.hi, y.lo));
    }

    /// Arguments on every path and every boundary between paths.
    fn hard_arguments(rng: &mut Rng) -> Vec<f64> {
        let mut v = Vec::new();
        let pi = std::f64::consts::PI;
        for edge in [
            PI_4,
            SQRT_EPS,
            SQRT_HALF_EPS,
            0.75 * pi,
            1.25 * pi,
            1.75 * pi,
            2.25 * pi,
            0.5 * pi,
            pi,
            1.5 * pi,
            2.0 * pi,
            2f64.powi(20) * pi / 2.0,
            1e-300,
            0.0,
        ] {
            for d in -3i64..=3 {
                let x = f64::from_bits((edge.to_bits() as i64 + d).max(0) as u64);
                v.extend([x, -x]);
            }
        }
        for k in [3i64, 5, 77, 1000, 123_456] {
            let x = k as f64 * pi / 2.0;
            v.extend((-2i64..=2).map(|d| f64::from_bits((x.to_bits() as i64 + d) as u64)));
        }
        v.extend([
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            f64::MAX,
            1e22,
            -3e9,
        ]);
        for (lo, hi) in [(-1.0, 1.0), (-8.0, 8.0), (-100.0, 100.0), (-2e6, 2e6)] {
            v.extend((0..20_000).map(|_| lo + (hi - lo) * rng.uniform()));
        }
        v
    }

    #[test]
    fn sin_cos_is_sin_and_cos() {
        let mut rng = Rng::seed(14);
        for x in hard_arguments(&mut rng) {
            for fused in [false, true] {
                let (s, c) = sin_cos(x, fused);
                let (ws, wc) = (sin(x, fused), cos(x, fused));
                assert!(
                    s.to_bits() == ws.to_bits() || (ws.is_nan() && s.is_nan()),
                    "sin({x:e})"
                );
                assert!(
                    c.to_bits() == wc.to_bits() || (wc.is_nan() && c.is_nan()),
                    "cos({x:e})"
                );
            }
        }
    }

    #[test]
    fn the_two_reduction_forms_differ_only_in_rounding() {
        let mut rng = Rng::seed(13);
        let mut differ = 0;
        for _ in 0..100_000 {
            let a = (rng.uniform() - 0.5) * 60.0;
            let (f, s) = (sin(a, true), sin(a, false));
            assert!(ulps(f, s) <= 1, "{a}");
            differ += (f != s) as usize;
        }
        // Both are within an ulp; the choice is visible on a fraction of arguments only.
        assert!(differ < 100_000 / 20, "{differ}");
    }
}
