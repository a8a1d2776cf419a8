//! What the parts of one Euler step cost in the kernel's widest AVX-512 group (issue 33,
//! point 2), on one thread: nanoseconds per lane of
//!
//! 1. the step's two divisions (`1 / |p|²` of each sensor), eight 8-lane divisions per
//!    32 lanes, each quotient depending on the last (as each step's on the one before);
//! 2. the sine and cosine (`trig::sin_cos_any`) of 32 lanes, on arguments that do not
//!    depend on the last result (throughput), and chained through the result (latency,
//!    as a step's heading is);
//! 3. the same sine and cosine computed in pieces of 8 and of 16 lanes, one after the
//!    other, to see whether fewer values alive at once (no spilled registers) pays.
//!
//! Compare with the kernel's whole lane-step at 32 lanes in the same run
//! (`--bench training -- --kernel-only --isa avx512 --lanes 32`). Needs AVX-512F.
//!
//! Run: `cargo bench -p goodbody-common --bench step_parts -- [--rounds R]`.

use std::hint::black_box;
use std::time::Instant;

use goodbody_common::kernel::Isa;
use goodbody_common::lanes::F;
use goodbody_common::trig;

mod support;
use support::arg;

/// Lanes of the widest AVX-512 group.
const N: usize = 32;
/// Iterations of each measured loop.
const ITERS: u64 = 5_000_000;

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn divisions() -> F<N> {
    let (mut a, mut b) = (black_box(F::<N>::splat(1.5)), black_box(F::<N>::splat(2.5)));
    let c = black_box(F::<N>::splat(1.000_000_1));
    for _ in 0..ITERS {
        a = c / a;
        b = c / b;
    }
    a + b
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn sin_cos_throughput() -> F<N> {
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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn sin_cos_latency() -> F<N> {
    let mut a = black_box(F::<N>(std::array::from_fn(|i| i as f64 * 0.1)));
    let mut acc = F::<N>::splat(0.0);
    for _ in 0..ITERS {
        let (s, c) = trig::sin_cos_any(a);
        acc = acc + s;
        a = c;
    }
    acc
}

/// `sin_cos_any` of 32 lanes as `N / C` pieces of `C` lanes.
#[inline(always)]
fn sin_cos_in_pieces<const C: usize>(a: F<N>) -> (F<N>, F<N>) {
    let (mut s, mut c) = (a, a);
    for k in 0..N / C {
        let (ps, pc) = trig::sin_cos_any(F::<C>(std::array::from_fn(|i| a.0[k * C + i])));
        s.0[k * C..(k + 1) * C].copy_from_slice(&ps.0);
        c.0[k * C..(k + 1) * C].copy_from_slice(&pc.0);
    }
    (s, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
unsafe fn sin_cos_pieces<const C: usize>() -> F<N> {
    let mut a = black_box(F::<N>(std::array::from_fn(|i| i as f64 * 0.1)));
    let d = black_box(F::<N>::splat(1e-3));
    let mut acc = F::<N>::splat(0.0);
    for _ in 0..ITERS {
        let (s, c) = sin_cos_in_pieces::<C>(a);
        acc = acc + s + c;
        a = a + d;
    }
    acc
}

/// Nanoseconds per lane of one call of `f` (`ITERS` iterations of 32 lanes), and its result.
fn time(f: impl FnOnce() -> F<N>) -> (f64, F<N>) {
    let t = Instant::now();
    let r = black_box(f());
    (
        t.elapsed().as_secs_f64() * 1e9 / (ITERS * N as u64) as f64,
        r,
    )
}

#[cfg(target_arch = "x86_64")]
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rounds = arg(&args, "--rounds", 3);
    if !Isa::Avx512.available() {
        println!("this CPU has no AVX-512F: nothing to measure");
        return;
    }
    println!("ns per lane, {N} lanes, AVX-512 build; {rounds} rounds");
    for round in 1..=rounds {
        // SAFETY (every call below): the CPU has AVX-512F, checked above.
        let (div, _) = time(|| unsafe { divisions() });
        let (thr, whole) = time(|| unsafe { sin_cos_throughput() });
        let (lat, _) = time(|| unsafe { sin_cos_latency() });
        let (p8, r8) = time(|| unsafe { sin_cos_pieces::<8>() });
        let (p16, r16) = time(|| unsafe { sin_cos_pieces::<16>() });
        assert_eq!(r8.to_bits(), whole.to_bits(), "pieces of 8 give other bits");
        assert_eq!(
            r16.to_bits(),
            whole.to_bits(),
            "pieces of 16 give other bits"
        );
        println!(
            "round={round} two_divisions={div:.3} sin_cos={thr:.3} sin_cos_chained={lat:.3} sin_cos_pieces_of_8={p8:.3} sin_cos_pieces_of_16={p16:.3}"
        );
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn main() {
    println!("x86-64 only: nothing to measure");
}
