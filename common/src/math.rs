//! goodbody's own logarithm, exponential and power for the optimizers and random draws.
//!
//! The platform's libm is not a fixed function: glibc 2.36 picks FMA or SSE2 variants of
//! `log`, `exp`, `pow` and `cos` by CPU, and they differ on 0.01–0.07% of arguments
//! (measured: 36, 206, 187 and 214 of 300,000 draws), so a training run that feeds them
//! random numbers would follow a different path on another cluster node. These functions
//! use IEEE operations only (fdlibm's algorithms, within one ulp for `ln` and `exp`), so
//! every machine computes the same bits. Sine, cosine and tangent come from [`crate::trig`].

const LN2_HI: f64 = 6.931_471_803_691_238e-1; // 0x3fe62e42_fee00000
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10; // 0x3dea39ef_35793c76
const INV_LN2: f64 = std::f64::consts::LOG2_E; // 1.44269504088896338700e+00, fdlibm's invln2
const TWO54: f64 = 1.801_439_850_948_198_4e16;

const P1: f64 = 1.666_666_666_666_660_2e-1;
const P2: f64 = -2.777_777_777_701_559_3e-3;
const P3: f64 = 6.613_756_321_437_934e-5;
const P4: f64 = -1.653_390_220_546_525_2e-6;
const P5: f64 = 4.138_136_797_057_238_5e-8;

const LG1: f64 = 6.666_666_666_666_735e-1;
const LG2: f64 = 3.999_999_999_940_942e-1;
const LG3: f64 = 2.857_142_874_366_239e-1;
const LG4: f64 = 2.222_219_843_214_978_4e-1;
const LG5: f64 = 1.818_357_216_161_805e-1;
const LG6: f64 = 1.531_383_769_920_937_3e-1;
const LG7: f64 = 1.479_819_860_511_658_6e-1;

/// `2^k` for `-1022 ≤ k ≤ 1023`.
fn pow2(k: i64) -> f64 {
    f64::from_bits(((k + 1023) as u64) << 52)
}

/// The natural logarithm (fdlibm `__ieee754_log`): `ln 0 = -∞`, NaN below 0, within one ulp.
pub fn ln(x: f64) -> f64 {
    if x.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if x == 0.0 {
        return f64::NEG_INFINITY;
    }
    if x == f64::INFINITY {
        return x;
    }
    let (mut x, mut k) = (x, 0i64);
    if x < f64::MIN_POSITIVE {
        k -= 54;
        x *= TWO54;
    }
    let bits = x.to_bits();
    let mut hx = (bits >> 32) as i64;
    k += (hx >> 20) - 1023;
    hx &= 0x000f_ffff;
    // Normalise x or x/2 into [sqrt(2)/2, sqrt(2)).
    let i = (hx + 0x95f64) & 0x10_0000;
    let x = f64::from_bits((((hx | (i ^ 0x3ff0_0000)) as u64) << 32) | (bits & 0xffff_ffff));
    k += i >> 20;
    let f = x - 1.0;
    let dk = k as f64;
    if (0x000f_ffff & (2 + hx)) < 3 {
        // |f| < 2^-20.
        if f == 0.0 {
            return if k == 0 {
                0.0
            } else {
                dk * LN2_HI + dk * LN2_LO
            };
        }
        let r = f * f * (0.5 - 0.333_333_333_333_333_3 * f);
        return if k == 0 {
            f - r
        } else {
            dk * LN2_HI - ((r - dk * LN2_LO) - f)
        };
    }
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let r = t2 + t1;
    let big = ((hx - 0x6147a) | (0x6b851 - hx)) > 0;
    if big {
        let hfsq = 0.5 * f * f;
        if k == 0 {
            f - (hfsq - s * (hfsq + r))
        } else {
            dk * LN2_HI - ((hfsq - (s * (hfsq + r) + dk * LN2_LO)) - f)
        }
    } else if k == 0 {
        f - s * (f - r)
    } else {
        dk * LN2_HI - ((s * (f - r) - dk * LN2_LO) - f)
    }
}

/// The exponential (fdlibm `__ieee754_exp`): overflow to ∞, underflow to 0, within one ulp.
pub fn exp(x: f64) -> f64 {
    if x.is_nan() {
        return x;
    }
    if x > 7.097_827_128_933_84e2 {
        return f64::INFINITY;
    }
    if x < -7.451_332_191_019_411e2 {
        return 0.0;
    }
    let ax = x.abs();
    if ax < 2f64.powi(-28) {
        return 1.0 + x;
    }
    let (hi, lo, k) = if ax > 0.5 * std::f64::consts::LN_2 {
        if ax < 1.5 * std::f64::consts::LN_2 {
            if x > 0.0 {
                (x - LN2_HI, LN2_LO, 1i64)
            } else {
                (x + LN2_HI, -LN2_LO, -1)
            }
        } else {
            let k = (INV_LN2 * x + if x > 0.0 { 0.5 } else { -0.5 }) as i64;
            let t = k as f64;
            (x - t * LN2_HI, t * LN2_LO, k)
        }
    } else {
        (x, 0.0, 0)
    };
    let r = if k == 0 { x } else { hi - lo };
    let t = r * r;
    let c = r - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
    if k == 0 {
        return 1.0 - ((r * c) / (c - 2.0) - r);
    }
    let y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi);
    if k >= -1021 {
        if k == 1024 {
            y * 2.0 * pow2(1023)
        } else {
            y * pow2(k)
        }
    } else {
        y * pow2(k + 1000) * pow2(-1000)
    }
}

/// `x^y` for `x ≥ 0` as `exp(y · ln x)` (exact for `x` of 0 and 1 and `y` of 0 and 1;
/// otherwise within a few ulps times `|y · ln x|`), NaN for negative `x`. It serves the
/// optimizers' random transforms, where determinism matters and the last ulps do not.
pub fn powf(x: f64, y: f64) -> f64 {
    if x.is_nan() || y.is_nan() || x < 0.0 {
        return f64::NAN;
    }
    if y == 0.0 || x == 1.0 {
        return 1.0;
    }
    if y == 1.0 {
        return x;
    }
    if x == 0.0 {
        return if y > 0.0 { 0.0 } else { f64::INFINITY };
    }
    exp(y * ln(x))
}

/// The tangent, as sine over cosine of [`crate::trig`].
pub fn tan(x: f64) -> f64 {
    let (s, c) = crate::trig::sin_cos(x);
    s / c
}

/// The cosine of [`crate::trig`].
pub fn cos(x: f64) -> f64 {
    crate::trig::sin_cos(x).1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        (a.to_bits() as i64).abs_diff(b.to_bits() as i64)
    }

    #[test]
    fn ln_and_exp_are_within_one_ulp_of_libm() {
        let mut rng = Rng::seed(3);
        let (mut worst_ln, mut worst_exp) = (0, 0);
        for _ in 0..200_000 {
            // Log-uniform over the whole positive range, subnormals included.
            let x = (-744.0 + 1453.0 * rng.uniform()).exp();
            worst_ln = worst_ln.max(ulps(ln(x), x.ln()));
            let y = -745.0 + 1454.0 * rng.uniform();
            worst_exp = worst_exp.max(ulps(exp(y), y.exp()));
            let u = rng.uniform();
            worst_ln = worst_ln.max(ulps(ln(u), u.ln()));
            let z = 2.0 * rng.uniform() - 1.0;
            worst_exp = worst_exp.max(ulps(exp(z), z.exp()));
        }
        assert!(worst_ln <= 1, "ln: worst {worst_ln} ulp");
        assert!(worst_exp <= 1, "exp: worst {worst_exp} ulp");
    }

    #[test]
    fn special_values() {
        assert_eq!(ln(1.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(ln(0.0), f64::NEG_INFINITY);
        assert!(ln(-1.0).is_nan() && ln(f64::NAN).is_nan());
        assert_eq!(ln(f64::INFINITY), f64::INFINITY);
        assert!(ulps(ln(std::f64::consts::E), std::f64::consts::E.ln()) <= 1);
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(1000.0), f64::INFINITY);
        assert_eq!(exp(-1000.0), 0.0);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        assert!(exp(f64::NAN).is_nan());
        assert!(ulps(exp(709.0), 709f64.exp()) <= 1);
        assert!(ulps(exp(-740.0), (-740f64).exp()) <= 1, "subnormal result");
        assert_eq!(powf(0.0, 0.5), 0.0);
        assert_eq!(powf(1.0, 7.0), 1.0);
        assert_eq!(powf(0.3, 1.0), 0.3);
        assert!(powf(-1.0, 0.5).is_nan());
        assert!((tan(0.5) - 0.5f64.tan()).abs() < 1e-15);
    }

    #[test]
    fn powf_is_close_to_libm_where_the_optimizers_use_it() {
        let mut rng = Rng::seed(5);
        for _ in 0..100_000 {
            let x = 2.0 * rng.uniform();
            let y = 1.0 / (1.0 + 30.0 * rng.uniform());
            let (a, b) = (powf(x, y), x.powf(y));
            assert!(
                (a - b).abs() <= 1e-14 * b.max(1e-300),
                "{x}^{y}: {a} vs {b}"
            );
        }
    }
}
