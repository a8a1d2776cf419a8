//! What the parts of one Euler step cost in each build's widest lane group (issue 33,
//! point 2): 32 lanes of the AVX-512 build, 16 of the AVX2 build, on one thread;
//! nanoseconds per lane of
//!
//! 1. the step's two divisions (`1 / |p|²` of each sensor), each quotient depending on
//!    the last (as each step's on the one before);
//! 2. the sine and cosine (`trig::sin_cos_any`), on arguments that do not depend on the
//!    last result (throughput), and chained through the result (latency, as a step's
//!    heading is);
//! 3. the same sine and cosine computed in pieces of 4, 8 and 16 lanes, one after the
//!    other, to see whether fewer values alive at once (fewer spilled registers) pays;
//!    each gives the same bits (asserted). (16 is the whole group in the AVX2 build.)
//!
//! Compare with the kernel's whole lane-step in the same run (`--bench training --
//! --kernel-only --isa avx512 --lanes 32`, `--isa avx2 --lanes 16`). Each build is
//! measured where the CPU has it.
//!
//! Run: `cargo bench -p goodbody-common --bench step_parts -- [--rounds R]`.

use std::hint::black_box;
use std::time::Instant;

use goodbody_common::kernel::Isa;
use goodbody_common::lanes::F;
use goodbody_common::trig;

mod support;
use support::arg;

/// Iterations of each measured loop.
const ITERS: u64 = 5_000_000;

/// `sin_cos_any` of `N` lanes as `N / C` pieces of `C` lanes.
#[inline(always)]
fn sin_cos_in_pieces<const N: usize, const C: usize>(a: F<N>) -> (F<N>, F<N>) {
    let (mut s, mut c) = (a, a);
    for k in 0..N / C {
        let (ps, pc) = trig::sin_cos_any(F::<C>(std::array::from_fn(|i| a.0[k * C + i])));
        s.0[k * C..(k + 1) * C].copy_from_slice(&ps.0);
        c.0[k * C..(k + 1) * C].copy_from_slice(&pc.0);
    }
    (s, c)
}

/// The measured loops of one build at its widest group of `$n` lanes.
macro_rules! parts {
    ($module:ident, $features:literal, $n:literal) => {
        #[cfg(target_arch = "x86_64")]
        mod $module {
            use super::*;

            pub const N: usize = $n;

            #[target_feature(enable = $features)]
            pub unsafe fn divisions() -> F<N> {
                let (mut a, mut b) = (black_box(F::<N>::splat(1.5)), black_box(F::<N>::splat(2.5)));
                let c = black_box(F::<N>::splat(1.000_000_1));
                for _ in 0..ITERS {
                    a = c / a;
                    b = c / b;
                }
                a + b
            }

            #[target_feature(enable = $features)]
            pub unsafe fn sin_cos_throughput() -> F<N> {
                let mut a = black_box(F::<N>(std::array::from_fn(|i| i as f64 * 0.1)));
                let d = black_box(F::<N>::splat(1e-3));
                let mut acc = F::<N>::splat(0.0);
                for _ in 0..ITERS {
                    let (s, c) = trig::sin_cos_any(a);
                    acc = acc + s + c;
                    a = a + d;
                }
                acc
            }

            #[target_feature(enable = $features)]
            pub unsafe fn sin_cos_latency() -> F<N> {
                let mut a = black_box(F::<N>(std::array::from_fn(|i| i as f64 * 0.1)));
                let mut acc = F::<N>::splat(0.0);
                for _ in 0..ITERS {
                    let (s, c) = trig::sin_cos_any(a);
                    acc = acc + s;
                    a = c;
                }
                acc
            }

            #[target_feature(enable = $features)]
            pub unsafe fn sin_cos_pieces<const C: usize>() -> F<N> {
                let mut a = black_box(F::<N>(std::array::from_fn(|i| i as f64 * 0.1)));
                let d = black_box(F::<N>::splat(1e-3));
                let mut acc = F::<N>::splat(0.0);
                for _ in 0..ITERS {
                    let (s, c) = sin_cos_in_pieces::<N, C>(a);
                    acc = acc + s + c;
                    a = a + d;
                }
                acc
            }
        }
    };
}

parts!(avx512, "avx512f,fma", 32);
parts!(avx2, "avx2,fma", 16);

/// Nanoseconds per lane of one call of `f` (`ITERS` iterations of `N` lanes), and its result.
fn time<const N: usize>(f: impl FnOnce() -> F<N>) -> (f64, F<N>) {
    let t = Instant::now();
    let r = black_box(f());
    (
        t.elapsed().as_secs_f64() * 1e9 / (ITERS * N as u64) as f64,
        r,
    )
}

/// One round of a build's loops: prints its line.
macro_rules! round {
    ($module:ident, $round:expr) => {{
        use $module::*;
        // SAFETY (every call below): the caller checked that the CPU has the build's features.
        let (div, _) = time(|| unsafe { divisions() });
        let (thr, whole) = time(|| unsafe { sin_cos_throughput() });
        let (lat, _) = time(|| unsafe { sin_cos_latency() });
        let (p4, r4) = time(|| unsafe { sin_cos_pieces::<4>() });
        let (p8, r8) = time(|| unsafe { sin_cos_pieces::<8>() });
        assert_eq!(r4.to_bits(), whole.to_bits(), "pieces of 4 give other bits");
        assert_eq!(r8.to_bits(), whole.to_bits(), "pieces of 8 give other bits");
        let (p16, r16) = time(|| unsafe { sin_cos_pieces::<16>() });
        assert_eq!(r16.to_bits(), whole.to_bits(), "pieces of 16 give other bits");
        println!(
            "isa={} lanes={N} round={} two_divisions={div:.3} sin_cos={thr:.3} sin_cos_chained={lat:.3} sin_cos_pieces_of_4={p4:.3} sin_cos_pieces_of_8={p8:.3} sin_cos_pieces_of_16={p16:.3}",
            stringify!($module),
            $round,
        );
    }};
}

#[cfg(target_arch = "x86_64")]
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds = arg(&args, "--rounds", 3);
    println!("ns per lane at each build's widest group; {rounds} rounds");
    for round in 1..=rounds {
        if Isa::Avx512.available() {
            round!(avx512, round);
        }
        if Isa::Avx2.available() {
            round!(avx2, round);
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn main() {
    println!("x86-64 only: nothing to measure");
}
