//! Fixed-width lane vectors as plain arrays, written so that LLVM turns every
//! operation into one (or a few) SIMD instructions of whatever instruction set the
//! calling function is compiled for.
//!
//! Every operation is an ordinary IEEE-754 double operation applied lane by lane, with
//! no reassociation, so a lane computes bit for bit what the scalar code computes.
//! The one fused operation, [`F::mul_add`], is correctly rounded everywhere (a single
//! instruction with FMA hardware, libm's exact `fma` without), so it too gives the
//! same bits on every instruction set.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// `N` doubles, one per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct F<const N: usize>(pub [f64; N]);

/// `N` lane masks: all ones (true) or all zeros (false) per lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct M<const N: usize>(pub [u64; N]);

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl<const N: usize> $trait for F<N> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, rhs: Self) -> Self {
                let mut out = [0.0; N];
                for i in 0..N {
                    out[i] = self.0[i] $op rhs.0[i];
                }
                F(out)
            }
        }
        impl<const N: usize> $trait<f64> for F<N> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, rhs: f64) -> Self {
                let mut out = [0.0; N];
                for i in 0..N {
                    out[i] = self.0[i] $op rhs;
                }
                F(out)
            }
        }
    };
}

lanewise!(Add, add, +);
lanewise!(Sub, sub, -);
lanewise!(Mul, mul, *);
lanewise!(Div, div, /);

impl<const N: usize> Neg for F<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|v| -v)
    }
}

impl<const N: usize> F<N> {
    /// Every lane set to `v`.
    #[inline(always)]
    pub fn splat(v: f64) -> Self {
        F([v; N])
    }

    /// `self · b + c` per lane with a single rounding.
    #[inline(always)]
    pub fn mul_add(self, b: Self, c: Self) -> Self {
        let mut out = [0.0; N];
        for i in 0..N {
            out[i] = self.0[i].mul_add(b.0[i], c.0[i]);
        }
        F(out)
    }

    /// Applies `f` to every lane.
    #[inline(always)]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut out = [0.0; N];
        for i in 0..N {
            out[i] = f(self.0[i]);
        }
        F(out)
    }

    /// The lanes' bit patterns.
    #[inline(always)]
    pub fn to_bits(self) -> [u64; N] {
        let mut out = [0u64; N];
        for i in 0..N {
            out[i] = self.0[i].to_bits();
        }
        out
    }

    /// Lanes from bit patterns.
    #[inline(always)]
    pub fn from_bits(bits: [u64; N]) -> Self {
        let mut out = [0.0; N];
        for i in 0..N {
            out[i] = f64::from_bits(bits[i]);
        }
        F(out)
    }

    /// `|v|` per lane (clears the sign bit).
    #[inline(always)]
    pub fn abs(self) -> Self {
        let mut b = self.to_bits();
        for v in b.iter_mut() {
            *v &= !(1u64 << 63);
        }
        Self::from_bits(b)
    }

    /// `self < rhs` per lane (false when either is NaN).
    #[inline(always)]
    pub fn lt(self, rhs: Self) -> M<N> {
        let mut out = [0u64; N];
        for i in 0..N {
            out[i] = if self.0[i] < rhs.0[i] { u64::MAX } else { 0 };
        }
        M(out)
    }

    /// Flips the sign of the lanes whose `sign` word has its top bit set.
    #[inline(always)]
    pub fn flip_sign(self, sign: [u64; N]) -> Self {
        let mut b = self.to_bits();
        for i in 0..N {
            b[i] ^= sign[i] & (1u64 << 63);
        }
        Self::from_bits(b)
    }
}

impl<const N: usize> M<N> {
    /// Lane `i` of `a` where the mask is set, else of `b`.
    #[inline(always)]
    pub fn select(self, a: F<N>, b: F<N>) -> F<N> {
        let (x, y) = (a.to_bits(), b.to_bits());
        let mut out = [0u64; N];
        for i in 0..N {
            out[i] = (x[i] & self.0[i]) | (y[i] & !self.0[i]);
        }
        F::from_bits(out)
    }

    /// Lanes set in both masks.
    #[inline(always)]
    pub fn and(self, rhs: Self) -> Self {
        let mut out = [0u64; N];
        for i in 0..N {
            out[i] = self.0[i] & rhs.0[i];
        }
        M(out)
    }

    /// Lanes set in `self` but not in `rhs`.
    #[inline(always)]
    pub fn and_not(self, rhs: Self) -> Self {
        let mut out = [0u64; N];
        for i in 0..N {
            out[i] = self.0[i] & !rhs.0[i];
        }
        M(out)
    }

    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        let mut acc = 0u64;
        for v in self.0 {
            acc |= v;
        }
        acc != 0
    }

    /// Whether lane `i` is set.
    #[inline(always)]
    pub fn get(self, i: usize) -> bool {
        self.0[i] != 0
    }
}
