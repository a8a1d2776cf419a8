//! The model in the reference code's own order of operations, for the `julia-order`
//! engines: how close can goodbody come to the reference's bits?
//!
//! goodbody's model ([`crate::sim`]) is the paper's equations with one fixed, portable
//! rounding. The paper's reference code (`env.jl` of github.com/jpp46/ARXIV2021, run with
//! Julia, Flux and OrdinaryDiffEq) computes the same equations with other roundings, and
//! the model's chaos turns last-bit differences into different outcomes for some
//! policies. Per Euler step it computes:
//!
//! - **sensor position** `[x, y] + R(α)·[lx, ly]` with `R = [cos α  −sin α; sin α  cos α]`:
//!   a 2×2 matrix–vector product, which Julia hands to BLAS (`dgemv`); OpenBLAS forms a
//!   2-row product by accumulating the column products from zero, `rx = cos·lx + (−sin)·ly`,
//!   and whether its C compiler fused that accumulation is not recorded anywhere
//!   ([`Fusion::rotation`]);
//! - **reading** `1.0 / norm(p)^2`: LinearAlgebra's `generic_norm2` of a 2-vector (the
//!   square root of `px² + py²`, scaled when that would underflow or overflow), then
//!   squared — [`reading`];
//! - **motors** Flux's `Dense`, `W·s .+ b` with `W = [0 w1; w2 0]` and `b = 0`: again
//!   `dgemv`, `m1 = 0·s1 + w1·s2` and `m2 = w2·s1 + 0·s2`, exact whether fused or not
//!   (the zero product is exactly zero, or NaN for an infinite reading, both ways); the
//!   added zero bias and the zeroed output can only change the sign of a zero, which
//!   nothing downstream can see, so they are left out;
//! - **dynamics** `v = sum(m)/2`, `du = (v·cos α, v·sin α, m2 − m1)`, with `sin` and `cos`
//!   Julia's own ([`crate::trig::julia`]), each called where the code calls it;
//! - **Euler** OrdinaryDiffEq's `Euler()` writes the update as `muladd(dt, du, uprev)`,
//!   a fused multiply-add on the reference's FMA CPUs ([`Fusion::euler`]).
//!
//! The distance is `√(x² + y²)` as in goodbody. The reference integrates t ∈ [0, 500] by
//! adding dt = 0.05 to t, and its last step may be shortened to land on t = 500; that can
//! move only the final state by a tiny fraction of a step and is not modelled.

use crate::sim::{Design, Outcome, Policy, SimParams, State, Stop};
use crate::trig::julia;

/// Which of the reference's multiply-adds are fused (one rounding) rather than a product
/// and a sum. Each is a fact about the reference's software and hardware that its
/// repository does not record; [`Fusion::REFERENCE`] is the choice this engine makes,
/// and `BENCHMARKS.md` measures all eight against the reference's published metrics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Fusion {
    /// Julia's argument reduction written with `muladd` (Julia 1.7 and later).
    pub reduction: bool,
    /// OpenBLAS's accumulation in the rotation product.
    pub rotation: bool,
    /// OrdinaryDiffEq's Euler update.
    pub euler: bool,
}

impl Fusion {
    /// The engine's choice: see `BENCHMARKS.md` ("julia-order") for the measurement.
    pub const REFERENCE: Fusion = Fusion {
        reduction: false,
        rotation: false,
        euler: true,
    };

    /// Every combination, for measurements.
    pub const ALL: [Fusion; 8] = {
        let mut all = [Fusion::REFERENCE; 8];
        let mut i = 0;
        while i < 8 {
            all[i] = Fusion {
                reduction: i & 1 != 0,
                rotation: i & 2 != 0,
                euler: i & 4 != 0,
            };
            i += 1;
        }
        all
    };

    /// A short name, `r0-b0-e1` for reduction, BLAS rotation and Euler unfused or fused.
    pub fn name(self) -> String {
        format!(
            "r{}-b{}-e{}",
            self.reduction as u8, self.rotation as u8, self.euler as u8
        )
    }

    /// Parses a [`Fusion::name`].
    pub fn parse(name: &str) -> Option<Fusion> {
        Fusion::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// `a·b + c`, fused or as a product and a sum.
#[inline(always)]
pub fn muladd(fused: bool, a: f64, b: f64, c: f64) -> f64 {
    if fused {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// `(rx, ry) = R(α)·l` as OpenBLAS's 2-row `dgemv` accumulates it.
#[inline(always)]
pub fn rotate(fused: bool, sin: f64, cos: f64, lx: f64, ly: f64) -> (f64, f64) {
    (
        muladd(fused, -sin, ly, cos * lx),
        muladd(fused, cos, ly, sin * lx),
    )
}

/// LinearAlgebra's `generic_norm2` of `(x, y)`.
#[inline(always)]
pub fn norm2(x: f64, y: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    // Julia's `max` propagates NaN.
    let maxabs = if ax.is_nan() || ay.is_nan() {
        f64::NAN
    } else {
        ax.max(ay)
    };
    if maxabs == 0.0 || maxabs.is_infinite() {
        return maxabs;
    }
    if norm2_is_plain(maxabs) {
        (x * x + y * y).sqrt()
    } else {
        let (sx, sy) = (ax / maxabs, ay / maxabs);
        maxabs * (sx * sx + sy * sy).sqrt()
    }
}

/// Whether [`norm2`] of a point with largest coordinate `maxabs` takes its plain path
/// (the SIMD kernel computes only that one and repairs the other lanes one by one).
#[inline(always)]
pub fn norm2_is_plain(maxabs: f64) -> bool {
    maxabs != 0.0 && (2.0 * maxabs * maxabs).is_finite() && maxabs * maxabs != 0.0
}

/// The light reading at `(px, py)`: `1.0 / norm(p)^2`.
#[inline(always)]
pub fn reading(px: f64, py: f64) -> f64 {
    let n = norm2(px, py);
    1.0 / (n * n)
}

/// One Euler step in the reference's order.
#[inline(always)]
pub fn euler_step(fusion: Fusion, design: &Design, policy: &Policy, s: &State, dt: f64) -> State {
    // Julia's `sin(α)` and `cos(α)`, both from one reduction (the same bits).
    let (sin, cos) = julia::sin_cos(s.a, fusion.reduction);
    let sensor = |l: crate::sim::Vec2| {
        let (rx, ry) = rotate(fusion.rotation, sin, cos, l.x, l.y);
        reading(s.x + rx, s.y + ry)
    };
    let (s1, s2) = (sensor(design.l1), sensor(design.l2));
    let m1 = 0.0 * s1 + policy.w1 * s2;
    let m2 = policy.w2 * s1 + 0.0 * s2;
    let v = (m1 + m2) / 2.0;
    State {
        x: muladd(fusion.euler, dt, v * cos, s.x),
        y: muladd(fusion.euler, dt, v * sin, s.y),
        a: muladd(fusion.euler, dt, m2 - m1, s.a),
    }
}

/// Runs one trajectory in the reference's order (the scalar `reference-julia-order`
/// engine); the scoring and stopping rules are [`crate::sim::simulate`]'s.
pub fn simulate(
    fusion: Fusion,
    design: &Design,
    policy: &Policy,
    start: State,
    params: &SimParams,
    stop: Stop,
) -> Outcome {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has just been found to support FMA.
        return unsafe { simulate_fma(fusion, design, policy, start, params, stop) };
    }
    simulate_any(fusion, design, policy, start, params, stop)
}

/// [`simulate`] compiled with FMA instructions (the same bits as libm's `fma`, faster).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn simulate_fma(
    fusion: Fusion,
    design: &Design,
    policy: &Policy,
    start: State,
    params: &SimParams,
    stop: Stop,
) -> Outcome {
    simulate_any(fusion, design, policy, start, params, stop)
}

#[inline(always)]
fn simulate_any(
    fusion: Fusion,
    design: &Design,
    policy: &Policy,
    start: State,
    params: &SimParams,
    stop: Stop,
) -> Outcome {
    crate::sim::run_steps(start, params, stop, |s| {
        euler_step(fusion, design, policy, s, params.dt)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Vec2;

    #[test]
    fn the_norm_scales_only_where_julias_does() {
        assert_eq!(norm2(3.0, 4.0), 5.0);
        assert_eq!(norm2(0.0, -0.0), 0.0);
        assert_eq!(norm2(f64::INFINITY, 1.0), f64::INFINITY);
        assert!(norm2(f64::NAN, 1.0).is_nan());
        // Tiny and huge points are scaled, so they neither underflow nor overflow.
        assert_eq!(norm2(3e-170, 4e-170), 5e-170);
        assert!((norm2(3e200, 4e200) / 5e200 - 1.0).abs() < 1e-15);
        assert!(!norm2_is_plain(3e-170) && !norm2_is_plain(4e200) && norm2_is_plain(1.0));
        // The reading is one over the rounded norm squared, not over px² + py².
        let (px, py) = (0.3f64, 0.7f64);
        let n = (px * px + py * py).sqrt();
        assert_eq!(reading(px, py), 1.0 / (n * n));
    }

    #[test]
    fn the_rotation_accumulates_from_the_first_column() {
        let (s, c) = (0.6, 0.8);
        assert_eq!(
            rotate(false, s, c, 0.5, 0.25),
            (c * 0.5 + -s * 0.25, s * 0.5 + c * 0.25)
        );
        assert_eq!(
            rotate(true, s, c, 0.5, 0.25),
            ((-s).mul_add(0.25, c * 0.5), c.mul_add(0.25, s * 0.5))
        );
    }

    #[test]
    fn a_step_is_the_model_within_rounding() {
        let design = Design::new(Vec2::new(0.5, 0.5), Vec2::new(0.5, -0.5));
        let policy = Policy::new(0.7, -0.3);
        let s = State {
            x: 2.0,
            y: -1.5,
            a: 3.7,
        };
        let ours = crate::sim::euler_step_with(crate::trig::Trig::Libm, &design, &policy, &s, 0.05);
        for fusion in Fusion::ALL {
            let theirs = euler_step(fusion, &design, &policy, &s, 0.05);
            for (a, b) in [(ours.x, theirs.x), (ours.y, theirs.y), (ours.a, theirs.a)] {
                assert!(
                    (a - b).abs() <= 1e-14 * a.abs().max(1.0),
                    "{}: {a} vs {b}",
                    fusion.name()
                );
            }
        }
        let names: std::collections::BTreeSet<_> = Fusion::ALL.iter().map(|f| f.name()).collect();
        assert_eq!(names.len(), 8);
        for f in Fusion::ALL {
            assert_eq!(Fusion::parse(&f.name()), Some(f));
        }
        assert_eq!(Fusion::parse("r2-b0-e1"), None);
    }
}
