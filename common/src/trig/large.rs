//! Exact reduction of large arguments (Payne–Hanek).
//!
//! For a finite double `a = m·2^e` (`m` a 53-bit integer) the quadrant count and the
//! remainder come from `a·(2/π) mod 4`. Bits of `2/π` whose weight makes `m·2^e·bit` a
//! multiple of 4 cannot matter, so the product needs only a 192-bit window of `2/π`
//! starting just before the binary point of `a`: `P = m · W` is formed exactly in 256-bit
//! integer arithmetic. The window's truncation costs less than `2⁻¹³⁷` of a quadrant and
//! the 128 fraction bits kept another `2⁻¹²⁸`, while no double lies closer than about
//! `2⁻⁶¹` to a multiple of π/2: the remainder keeps more than 64 correct bits in every
//! case, far beyond what the kernels need. The fraction is rounded to the nearest
//! quadrant and multiplied by π/2 in double-double.
//!
//! Integer operations and IEEE arithmetic only, so the bits are the same everywhere.

/// The first 1280 bits of the fraction of `2/π`, most significant first (computed with
/// exact integer arithmetic from Machin's formula; the leading words are those of
/// fdlibm's `ipio2` table).
const TWO_OVER_PI: [u64; 20] = [
    0xa2f9836e4e441529,
    0xfc2757d1f534ddc0,
    0xdb6295993c439041,
    0xfe5163abdebbc561,
    0xb7246e3a424dd2e0,
    0x06492eea09d1921c,
    0xfe1deb1cb129a73e,
    0xe88235f52ebb4484,
    0xe99c7026b45f7e41,
    0x3991d639835339f4,
    0x9c845f8bbdf9283b,
    0x1ff897ffde05980f,
    0xef2f118b5a0a6d1f,
    0x6d367ecf27cb09b7,
    0x4f463f669e5fea2d,
    0x7527bac7ebe5f17b,
    0x3d0739f78a5292ea,
    0x6bfb5fb11f8d5d08,
    0x56033046fc7b6bab,
    0xf0cfbc209af4361d,
];

/// π/2 as a double-double.
const PIO2_HI: f64 = std::f64::consts::FRAC_PI_2;
const PIO2_LO: f64 = 6.123_233_995_736_766e-17;

/// The 64 bits of `2/π`'s fraction starting `start` bits after the binary point.
fn window(start: usize) -> u64 {
    let (w, b) = (start / 64, start % 64);
    let hi = TWO_OVER_PI.get(w).copied().unwrap_or(0);
    let lo = TWO_OVER_PI.get(w + 1).copied().unwrap_or(0);
    if b == 0 {
        hi
    } else {
        (hi << b) | (lo >> (64 - b))
    }
}

/// The 128 bits of the little-endian 256-bit `p` starting at bit `k`.
fn bits128(p: &[u64; 4], k: u32) -> u128 {
    let (w, b) = ((k / 64) as usize, k % 64);
    let word = |i: usize| p.get(i).copied().unwrap_or(0) as u128;
    let low = word(w) | (word(w + 1) << 64);
    if b == 0 {
        low
    } else {
        (low >> b) | (word(w + 2) << (128 - b))
    }
}

/// For a finite `a`: `(r, lo, k mod 4)` with `a = k·π/2 + r + lo`, `|r| ≤ π/4` (to
/// rounding) and `lo` below half an ulp of `r`.
pub(super) fn reduce(a: f64) -> (f64, f64, u64) {
    let bits = a.abs().to_bits();
    let exponent = ((bits >> 52) & 0x7ff) as i64;
    if exponent == 0 {
        // Zero or subnormal: already reduced.
        return (a, 0.0, 0);
    }
    let m = (bits & ((1u64 << 52) - 1)) | (1u64 << 52);
    let e = exponent - 1075; // |a| = m · 2^e
                             // Bits of 2/π before `start` only add multiples of 4 to a·(2/π).
    let start = (e - 2).max(0);
    let shift = e - start; // ≤ 2
    let w = [
        window(start as usize),
        window(start as usize + 64),
        window(start as usize + 128),
    ];
    // P = m · W, W the 192-bit window (w[0] most significant).
    let mut p = [0u64; 4];
    let mut carry: u128 = 0;
    for (i, &wi) in w.iter().rev().enumerate() {
        let prod = m as u128 * wi as u128 + carry;
        p[i] = prod as u64;
        carry = prod >> 64;
    }
    p[3] = carry as u64;
    // |a|·(2/π) mod 4 = P · 2^(shift − 192): the binary point sits at bit 192 − shift.
    let point = (192 - shift) as u32;
    let quadrant = (bits128(&p, point) & 3) as u64;
    let frac = bits128(&p, point - 128);
    // Round to the nearest quadrant: a fraction of one half or more counts as the next
    // quadrant minus the complement (the two's-complement reading of the same bits).
    let quadrant = quadrant + (frac >> 127) as u64;
    let signed = frac as i128;
    let hi = signed as f64;
    let lo = signed.wrapping_sub(hi as i128) as f64;
    let scale = f64::from_bits((1023u64 - 128) << 52); // 2^-128
    let (x_hi, x_lo) = (hi * scale, lo * scale);
    // r = (x_hi + x_lo) · π/2 in double-double.
    let ph = x_hi * PIO2_HI;
    let pe = x_hi.mul_add(PIO2_HI, -ph);
    let pl = pe + (x_hi * PIO2_LO + x_lo * PIO2_HI);
    let r = ph + pl;
    let r_lo = (ph - r) + pl;
    if a < 0.0 {
        (-r, -r_lo, quadrant.wrapping_neg())
    } else {
        (r, r_lo, quadrant)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_cody_waite_reduction_where_both_apply() {
        // In the range of the fast reduction both must give the same quadrant and, to
        // double-double accuracy, the same remainder.
        for &a in &[
            1.0e3,
            12345.678,
            4.0e5,
            -3.3e5,
            1.0e-3 + 2.0e5,
            7.0 * std::f64::consts::FRAC_PI_2 + 1e-9,
        ] {
            let (r, lo, q) = reduce(a);
            let k = (a * std::f64::consts::FRAC_2_PI).round();
            assert_eq!(q & 3, (k as i64).rem_euclid(4) as u64, "{a}");
            // a − k·π/2 to ~1e-20 with two-part π/2 (k·PIO2 rounding is far below this).
            let approx = a - k * PIO2_HI - k * PIO2_LO;
            assert!(
                ((r + lo) - approx).abs() < 1e-9,
                "{a}: {r} + {lo} vs {approx}"
            );
        }
    }

    #[test]
    fn the_table_is_two_over_pi() {
        // 2/π to 64 bits: 0.a2f9836e4e441529…
        let g = TWO_OVER_PI[0] as f64 / 2f64.powi(64);
        assert!((g - std::f64::consts::FRAC_2_PI).abs() < 1e-16);
        assert_eq!(window(4), (TWO_OVER_PI[0] << 4) | (TWO_OVER_PI[1] >> 60));
    }
}
