//! The fast simulation kernel: many trajectories advanced together in SIMD lanes.
//!
//! [`simulate_batch`] runs a list of trajectories (policy × start state) of one design
//! and returns the same [`Outcome`]s as [`sim::simulate`] would, lane by lane:
//!
//! - **Lanes**: `LANES` trajectories per step, held in fixed arrays that LLVM maps
//!   to SIMD registers; each lane performs exactly the scalar reference's IEEE
//!   operations in the same order (no fused multiply-add in the model), with the same
//!   sine/cosine ([`trig`]), so every outcome is the reference's, bit for bit
//!   (`Options::arithmetic` swaps in the platform's libm, or the paper's reference code's
//!   order of operations with its fused multiply-adds, on both sides).
//! - **Refill**: a lane whose trajectory ends takes the next one from the list, so
//!   finished trajectories do not burn cycles.
//! - **Early stops**: success (with [`Stop::Early`]), a non-finite state, and the
//!   provable bound of [`bound`]: the trajectory can no longer come closer than its
//!   minimum so far, so neither its score nor its success can change.
//! - **Dispatch**: the same code is compiled for AVX-512, AVX2 and the x86-64
//!   baseline; [`Isa::detect`] picks the best the CPU has at run time, so one portable
//!   binary is fast everywhere. Results are bit-identical on every instruction set,
//!   for every lane count and for every order of trajectories.
//!
//! Differences from the scalar reference: the minimum distance is tracked squared
//! (`sqrt` is monotone, so the final `sqrt` of the minimum is the minimum of the
//! `sqrt`s), and `steps_executed` counts the steps actually run, which for a
//! non-finite or provably hopeless trajectory can be a few more or many fewer than
//! the reference's (those checks run every `CHECK_INTERVAL` steps of the trajectory's
//! own count, so the figure is still a function of the trajectory alone). [`Stop::Never`] is served by the scalar reference itself.

pub mod bound;
pub mod choice;

use crate::arithmetic::Arithmetic;
use crate::julia_order::{self, Fusion};
use crate::lanes::F;
use crate::sim::{self, Design, Outcome, Policy, SimParams, State, Stop, Vec2};
use crate::trig;
use crate::trig::julia;
use bound::Reach;

/// Steps between checks for finished, non-finite and hopeless lanes.
const CHECK_INTERVAL: u32 = 64;

/// One trajectory to run: a policy from a start state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    /// The weights this trajectory is driven by.
    pub policy: Policy,
    /// The start state.
    pub start: State,
}

/// The instruction sets the kernel is compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// x86-64 AVX-512F (8 doubles per register).
    Avx512,
    /// x86-64 AVX2 with FMA (4 doubles per register).
    Avx2,
    /// Whatever the target's baseline is (SSE2 on x86-64).
    Baseline,
}

crate::names::named!(Isa, "instruction set");

impl Isa {
    /// Every instruction set the kernel is built for, widest first.
    pub const ALL: [Isa; 3] = [Isa::Avx512, Isa::Avx2, Isa::Baseline];

    /// The best instruction set this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// The instruction set's name.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Baseline => "baseline",
        }
    }

    /// Whether this CPU can run code compiled for the instruction set.
    pub fn available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// Runs every trajectory of `items` for `design` and writes outcome `i` to `out[i]`,
/// with the best instruction set of this CPU.
///
/// # Panics
/// If `out` is shorter than `items` (a programming error, not an input error).
pub fn simulate_batch(
    design: &Design,
    params: &SimParams,
    stop: Stop,
    items: &[Trajectory],
    out: &mut [Outcome],
) {
    simulate_batch_with(Isa::detect(), design, params, stop, items, out);
}

/// How the kernel runs (for tests and measurements; the defaults are what the
/// campaign uses).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// The instruction set (one the CPU lacks falls back to the best available one).
    /// In a process that installed a measured [`choice`], that choice decides instead,
    /// unless `lanes` forces a width.
    pub isa: Isa,
    /// Stop provably hopeless trajectories early ([`bound`]); never changes an outcome.
    pub prune: bool,
    /// The arithmetic of a step: goodbody's (the default); goodbody's with each lane's
    /// sine and cosine from the platform's libm, slow but the `reference-libm` engine's
    /// bits; or the reference code's order of operations ([`crate::julia_order`]).
    pub arithmetic: Arithmetic,
    /// Lanes per group: 0 lets the installed [`choice`] or else [`lane_group`] choose
    /// for the batch; any width of [`Isa::lane_widths`] may be forced, with `isa` (for
    /// measurements; every width gives the same bits). Another value is treated as 0.
    pub lanes: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            isa: Isa::detect(),
            prune: true,
            arithmetic: Arithmetic::Goodbody,
            lanes: 0,
        }
    }
}

impl Isa {
    /// The lane-group widths the kernel is built with for this instruction set (whole
    /// registers: 4 lanes are one AVX2 register or one 256-bit half of AVX-512), each with
    /// its cost per lane-step relative to the cheapest, measured on full groups
    /// (BENCHMARKS.md, issue 20: Intel Xeon with AVX-512 FP16, both builds).
    pub fn lane_widths(self) -> &'static [(usize, f64)] {
        match self {
            Isa::Avx512 => &[(4, 2.51), (8, 1.36), (16, 1.27), (24, 1.31), (32, 1.0)],
            Isa::Avx2 => &[(4, 1.59), (8, 1.23), (12, 1.13), (16, 1.0)],
            Isa::Baseline => &[(4, 1.0)],
        }
    }
}

/// The lane-group width for a batch of `n` trajectories: the one whose full rounds cost
/// least, `⌈n / N⌉ · N · cost(N)` — so a batch that fills its groups exactly (24
/// trajectories: one 24-lane AVX-512 group, two 12-lane AVX2 groups) leaves no lane idle,
/// and a large batch gets the cheapest width. Ties go to the wider group.
///
/// ```
/// use goodbody_common::kernel::{lane_group, Isa};
/// assert_eq!(lane_group(Isa::Avx512, 4), 4); // one training evaluation
/// assert_eq!(lane_group(Isa::Avx512, 24), 24); // one separable NES generation
/// assert_eq!(lane_group(Isa::Avx2, 24), 12);
/// assert_eq!(lane_group(Isa::Avx512, 64), 32); // sixteen random search candidates
/// assert_eq!(lane_group(Isa::Avx2, 64), 16);
/// assert_eq!(lane_group(Isa::Avx2, 484), 16); // a row of the sweep
/// ```
pub fn lane_group(isa: Isa, n: usize) -> usize {
    let n = n.max(1);
    let mut best = (f64::INFINITY, 0);
    for &(width, cost) in isa.lane_widths() {
        let total = n.div_ceil(width) as f64 * width as f64 * cost;
        if total <= best.0 {
            best = (total, width);
        }
    }
    best.1
}

/// [`simulate_batch`] with a chosen instruction set.
pub fn simulate_batch_with(
    isa: Isa,
    design: &Design,
    params: &SimParams,
    stop: Stop,
    items: &[Trajectory],
    out: &mut [Outcome],
) {
    simulate_batch_opts(
        Options {
            isa,
            ..Options::default()
        },
        design,
        params,
        stop,
        items,
        out,
    );
}

/// [`simulate_batch`] with explicit [`Options`].
pub fn simulate_batch_opts(
    opts: Options,
    design: &Design,
    params: &SimParams,
    stop: Stop,
    items: &[Trajectory],
    out: &mut [Outcome],
) {
    assert!(out.len() >= items.len(), "one outcome slot per trajectory");
    if stop == Stop::Never {
        for (o, t) in out.iter_mut().zip(items) {
            *o = opts
                .arithmetic
                .simulate(design, &t.policy, t.start, params, stop);
        }
        return;
    }
    let job = Job {
        prune: opts.prune,
        arithmetic: opts.arithmetic,
        ..Job::new(design, params, stop)
    };
    let (isa, lanes) = build_for(opts, items.len());
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports AVX-512F (checked by `available`/`detect`).
        Isa::Avx512 => unsafe { run_avx512(&job, lanes, items, out) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU supports AVX2 (checked by `available`/`detect`).
        Isa::Avx2 => unsafe { run_avx2(&job, lanes, items, out) },
        _ => run_lanes::<4, false>(&job, items, out),
    }
}

/// The build and lane width a batch of `n` trajectories runs with: a width forced in
/// `opts` on `opts.isa` (or the best build available when the CPU lacks it); else this
/// process's measured [`choice`] when one is installed; else `opts.isa` at
/// [`lane_group`]'s width. Every answer gives the same bits.
fn build_for(opts: Options, n: usize) -> (Isa, usize) {
    let isa = if opts.isa.available() {
        opts.isa
    } else {
        Isa::detect()
    };
    if isa.lane_widths().iter().any(|&(w, _)| w == opts.lanes) {
        return (isa, opts.lanes);
    }
    match choice::installed().and_then(|c| c.for_batch(n)) {
        Some((chosen, lanes)) if chosen.available() => (chosen, lanes),
        _ => (isa, lane_group(isa, n)),
    }
}

/// Scores one policy in all four environments with the kernel (the four
/// trajectories share one lane group).
pub fn score_policy(
    design: &Design,
    policy: &Policy,
    params: &SimParams,
    stop: Stop,
) -> [Outcome; sim::ENVIRONMENTS] {
    let items = params.start_states().map(|start| Trajectory {
        policy: *policy,
        start,
    });
    let mut out = [Outcome {
        min_distance: f64::INFINITY,
        success: false,
        steps_executed: 0,
    }; sim::ENVIRONMENTS];
    simulate_batch(design, params, stop, &items, &mut out);
    out
}

/// Defines a lane kernel's instruction-set builds: `$avx512` and `$avx2` run the generic
/// `$run::<N, UNMASKED>` at each lane width of [`Isa::lane_widths`], compiled for that
/// instruction set (the paper kernel's and the general model's, `general/kernel.rs`, share
/// it). `UNMASKED` is whether a chunk's shared steps run without lane masks ([`advance`]):
/// so in the AVX-512 build's groups of 16 or more lanes, where it was measured faster
/// (0.82× the time per lane-step at 24 lanes, 0.96× at 16, 1.00× at 32), and not in its
/// 4- and 8-lane groups (1.10× and 1.15×) nor in the AVX2 build (no gain shown: 1.03–1.08×,
/// within what identical code measured): BENCHMARKS.md, issue 33 point 2.
///
/// # Safety of the defined functions
/// Callable only on a CPU with the instruction set (checked by `Isa::available`).
macro_rules! isa_builds {
    ($job:ty, $item:ty, $run:ident, $avx512:ident, $avx2:ident) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f,fma")]
        unsafe fn $avx512(job: &$job, lanes: usize, items: &[$item], out: &mut [Outcome]) {
            match lanes {
                4 => $run::<4, false>(job, items, out),
                8 => $run::<8, false>(job, items, out),
                16 => $run::<16, true>(job, items, out),
                24 => $run::<24, true>(job, items, out),
                _ => $run::<32, true>(job, items, out),
            }
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn $avx2(job: &$job, lanes: usize, items: &[$item], out: &mut [Outcome]) {
            match lanes {
                4 => $run::<4, false>(job, items, out),
                8 => $run::<8, false>(job, items, out),
                12 => $run::<12, false>(job, items, out),
                _ => $run::<16, false>(job, items, out),
            }
        }
    };
}
pub(crate) use isa_builds;

// Each build runs the widths of `Isa::lane_widths`. Wide groups (16 or more lanes: two
// or more AVX-512 registers, four AVX2 registers per value) give enough independent work
// to hide the latency of the sine/cosine and the divisions; narrow ones keep a small
// batch (the four trajectories of one evaluation) from stepping idle lanes.
isa_builds!(Job, Trajectory, run_lanes, run_avx512, run_avx2);

/// What every trajectory of a batch shares.
struct Job {
    design: Design,
    params: SimParams,
    stop: Stop,
    /// `q < success_q` ⇔ `sqrt(q) < success_radius`.
    success_q: f64,
    l1: f64,
    l2: f64,
    prune: bool,
    arithmetic: Arithmetic,
}

impl Job {
    fn new(design: &Design, params: &SimParams, stop: Stop) -> Self {
        Self {
            design: *design,
            params: *params,
            stop,
            success_q: squared_threshold(params.success_radius),
            l1: design.l1.x.hypot(design.l1.y),
            l2: design.l2.x.hypot(design.l2.y),
            prune: true,
            arithmetic: Arithmetic::Goodbody,
        }
    }
}

/// The smallest `q` with `sqrt(q) ≥ r`, so that `q < result` ⇔ `sqrt(q) < r`.
pub(crate) fn squared_threshold(r: f64) -> f64 {
    let mut q = r * r;
    while q > 0.0 && f64::from_bits(q.to_bits() - 1).sqrt() >= r {
        q = f64::from_bits(q.to_bits() - 1);
    }
    while q.sqrt() < r {
        q = f64::from_bits(q.to_bits() + 1);
    }
    q
}

/// The state of `N` lanes.
struct Lanes<const N: usize> {
    x: F<N>,
    y: F<N>,
    a: F<N>,
    w1: F<N>,
    w2: F<N>,
    /// Smallest squared distance so far.
    qmin: F<N>,
    /// Which trajectory each lane runs (`usize::MAX`: idle).
    item: [usize; N],
    /// Steps executed per lane (a multiple of `CHECK_INTERVAL` until the lane ends).
    done: [u32; N],
    /// Whether the lane has succeeded (with [`Stop::Early`] it then stops).
    succeeded: [bool; N],
    reach: [Reach; N],
}

/// An idle lane's harmless state: far from the light, not moving.
const IDLE: State = State {
    x: 3.0,
    y: 3.0,
    a: 0.0,
};

#[inline(always)]
fn run_lanes<const N: usize, const UNMASKED: bool>(
    job: &Job,
    items: &[Trajectory],
    out: &mut [Outcome],
) {
    let p = &job.params;
    let mut lanes = Lanes::<N> {
        x: F::splat(IDLE.x),
        y: F::splat(IDLE.y),
        a: F::splat(IDLE.a),
        w1: F::splat(0.0),
        w2: F::splat(0.0),
        qmin: F::splat(f64::INFINITY),
        item: [usize::MAX; N],
        done: [0; N],
        succeeded: [false; N],
        reach: [Reach::new(0.0, 0.0, 0.0, 0.0, 0.0); N],
    };
    let mut next = 0;
    loop {
        // Refill idle lanes; a trajectory that needs no step at all ends at once.
        let mut active = 0;
        for i in 0..N {
            while lanes.item[i] == usize::MAX && next < items.len() {
                let t = &items[next];
                lanes.item[i] = next;
                lanes.x.0[i] = t.start.x;
                lanes.y.0[i] = t.start.y;
                lanes.a.0[i] = t.start.a;
                lanes.w1.0[i] = t.policy.w1;
                lanes.w2.0[i] = t.policy.w2;
                let q = t.start.x * t.start.x + t.start.y * t.start.y;
                lanes.qmin.0[i] = if q < f64::INFINITY { q } else { f64::INFINITY };
                lanes.done[i] = 0;
                lanes.succeeded[i] = q < job.success_q;
                lanes.reach[i] = Reach::new(job.l1, job.l2, t.policy.w1, t.policy.w2, p.dt);
                next += 1;
                retire_lane(job, &mut lanes, i, out);
            }
            active += (lanes.item[i] != usize::MAX) as usize;
        }
        if active == 0 {
            return;
        }
        advance::<N, UNMASKED>(job, &mut lanes);
        for i in 0..N {
            if lanes.item[i] != usize::MAX {
                retire_lane(job, &mut lanes, i, out);
            }
        }
    }
}

/// Runs one chunk of `CHECK_INTERVAL` steps on every lane. A lane stops counting
/// (its minimum and step count freeze) when it reaches its step budget or, with
/// [`Stop::Early`], at its first successful state; its later states are discarded.
/// Every lane starts its trajectory at a chunk boundary, so each trajectory's checks
/// fall on multiples of `CHECK_INTERVAL` of its own steps whatever its neighbours do.
#[inline(always)]
fn advance<const N: usize, const UNMASKED: bool>(job: &Job, lanes: &mut Lanes<N>) {
    match job.arithmetic {
        Arithmetic::Goodbody => advance_with::<N, UNMASKED>(job, lanes, GoodbodyRule),
        Arithmetic::Libm => advance_with::<N, UNMASKED>(job, lanes, LibmRule),
        Arithmetic::Julia(f) => advance_with::<N, UNMASKED>(job, lanes, JuliaRule(f)),
    }
}

/// One step's arithmetic on every lane. A trait with always-inlined methods rather than
/// a closure: a closure is compiled as a function of its own, without the instruction
/// set of the `#[target_feature]` build that calls it, which made every step run on the
/// baseline x86-64 instructions (measured: the fast sweep 2.7 times slower).
trait StepRule {
    /// The next `(x, y, a)` of every lane.
    fn step<const N: usize>(&self, d: &Design, dt: f64, u: Xya<N>, w: (F<N>, F<N>)) -> Xya<N>;
}

/// goodbody's step with goodbody's sine/cosine.
struct GoodbodyRule;
/// goodbody's step with the platform's libm.
struct LibmRule;
/// The reference code's step.
struct JuliaRule(Fusion);

impl StepRule for GoodbodyRule {
    #[inline(always)]
    fn step<const N: usize>(&self, d: &Design, dt: f64, u: Xya<N>, w: (F<N>, F<N>)) -> Xya<N> {
        goodbody_step(d, dt, trig::sin_cos_any(u.2), u, w)
    }
}

impl StepRule for LibmRule {
    #[inline(always)]
    fn step<const N: usize>(&self, d: &Design, dt: f64, u: Xya<N>, w: (F<N>, F<N>)) -> Xya<N> {
        goodbody_step(d, dt, libm_sin_cos(u.2), u, w)
    }
}

impl StepRule for JuliaRule {
    #[inline(always)]
    fn step<const N: usize>(&self, d: &Design, dt: f64, u: Xya<N>, w: (F<N>, F<N>)) -> Xya<N> {
        julia_step(self.0, d, dt, u, w)
    }
}

/// [`advance`] with one step's arithmetic.
#[inline(always)]
fn advance_with<const N: usize, const UNMASKED: bool>(
    job: &Job,
    lanes: &mut Lanes<N>,
    rule: impl StepRule,
) {
    let d = &job.design;
    let dt = job.params.dt;
    let p = &job.params;
    let early = job.stop == Stop::Early;
    let thr = F::<N>::splat(job.success_q);
    let (mut x, mut y, mut a, mut qmin) = (lanes.x, lanes.y, lanes.a, lanes.qmin);
    let (w1, w2) = (lanes.w1, lanes.w2);
    // Steps each lane may still count in this chunk (0 for idle or finished lanes).
    let mut budget = F::<N>::splat(0.0);
    for i in 0..N {
        if lanes.item[i] != usize::MAX && !(early && lanes.succeeded[i]) {
            budget.0[i] = (p.steps - lanes.done[i]).min(CHECK_INTERVAL) as f64;
        }
    }
    // Step (1-based) at which a lane succeeded in this chunk, else its budget.
    let mut counted = budget;
    let mut live = F::<N>::splat(0.0).lt(budget);
    // In the AVX-512 build, first the steps every working lane counts (the smallest
    // budget among them) without masks: an idle lane steps harmlessly in place and its
    // minimum is reset at its refill. With `Stop::Early` the first step at which any
    // lane succeeds ends this phase (a working lane cannot have succeeded before the
    // chunk: it would have retired). Then the masked steps, as every build had them.
    let shared = shared_steps::<N, UNMASKED>(&budget);
    let mut k = 0.0;
    while k < shared {
        (x, y, a) = rule.step(d, dt, (x, y, a), (w1, w2));
        let q = x * x + y * y;
        qmin = q.lt(qmin).select(q, qmin);
        k += 1.0;
        if early && qmin.lt(thr).and(live).any() {
            break;
        }
    }
    if early {
        let hit = qmin.lt(thr).and(live);
        counted = hit.select(F::splat(k), counted);
        live = live.and_not(hit);
    }
    live = live.and(F::splat(k).lt(budget));
    while k < CHECK_INTERVAL as f64 && live.any() {
        (x, y, a) = rule.step(d, dt, (x, y, a), (w1, w2));
        let q = x * x + y * y;
        qmin = q.lt(qmin).and(live).select(q, qmin);
        k += 1.0;
        if early {
            let hit = qmin.lt(thr).and(live);
            counted = hit.select(F::splat(k), counted);
            live = live.and_not(hit);
        }
        live = live.and(F::splat(k).lt(budget));
    }
    for i in 0..N {
        if lanes.item[i] != usize::MAX {
            lanes.done[i] += counted.0[i] as u32;
            lanes.succeeded[i] |= qmin.0[i] < job.success_q;
        }
    }
    lanes.x = x;
    lanes.y = y;
    lanes.a = a;
    lanes.qmin = qmin;
}

/// The steps of a chunk that every working lane counts, to run without masks: the
/// smallest nonzero budget, or 0 (no unmasked steps) in a build without them or when no
/// lane works.
#[inline(always)]
pub(crate) fn shared_steps<const N: usize, const UNMASKED: bool>(budget: &F<N>) -> f64 {
    if !UNMASKED {
        return 0.0;
    }
    budget
        .0
        .iter()
        .copied()
        .filter(|&b| b > 0.0)
        .reduce(f64::min)
        .unwrap_or(0.0)
}

/// Every lane's `(x, y, a)`.
type Xya<const N: usize> = (F<N>, F<N>, F<N>);

/// goodbody's Euler step on every lane, given each lane's `(sin a, cos a)`.
#[inline(always)]
fn goodbody_step<const N: usize>(
    d: &Design,
    dt: f64,
    (sin, cos): (F<N>, F<N>),
    (x, y, a): Xya<N>,
    (w1, w2): (F<N>, F<N>),
) -> Xya<N> {
    let p1x = x + cos * d.l1.x - sin * d.l1.y;
    let p1y = y + sin * d.l1.x + cos * d.l1.y;
    let p2x = x + cos * d.l2.x - sin * d.l2.y;
    let p2y = y + sin * d.l2.x + cos * d.l2.y;
    let s1 = F::splat(1.0) / (p1x * p1x + p1y * p1y);
    let s2 = F::splat(1.0) / (p2x * p2x + p2y * p2y);
    let m1 = w1 * s2;
    let m2 = w2 * s1;
    let v = (m1 + m2) * 0.5;
    (x + (v * cos) * dt, y + (v * sin) * dt, a + (m2 - m1) * dt)
}

/// The reference code's Euler step on every lane ([`julia_order::euler_step`], lane by
/// lane the same operations, Julia's sine and cosine included).
#[inline(always)]
fn julia_step<const N: usize>(
    f: Fusion,
    d: &Design,
    dt: f64,
    (x, y, a): Xya<N>,
    (w1, w2): (F<N>, F<N>),
) -> Xya<N> {
    // Julia's sine and cosine lane by lane: measured faster here than computing every
    // branch of its reduction in vectors and selecting (BENCHMARKS.md, "julia-order").
    let (mut sin, mut cos) = (a, a);
    for i in 0..N {
        (sin.0[i], cos.0[i]) = julia::sin_cos(a.0[i], f.reduction);
    }
    let nsin = -sin;
    let reading = |l: Vec2| {
        let (lx, ly) = (F::<N>::splat(l.x), F::<N>::splat(l.y));
        let (rx, ry) = if f.rotation {
            (nsin.mul_add(ly, cos * lx), cos.mul_add(ly, sin * lx))
        } else {
            (cos * lx + nsin * ly, sin * lx + cos * ly)
        };
        let (px, py) = (x + rx, y + ry);
        let n = (px * px + py * py).map(f64::sqrt);
        let mut s = F::splat(1.0) / (n * n);
        // Lanes where Julia's norm returns early or scales: exactly, one by one.
        let (ax, ay) = (px.abs(), py.abs());
        let m = ax.lt(ay).select(ay, ax);
        for i in 0..N {
            if !julia_order::norm2_is_plain(m.0[i]) {
                s.0[i] = julia_order::reading(px.0[i], py.0[i]);
            }
        }
        s
    };
    let (s1, s2) = (reading(d.l1), reading(d.l2));
    let zero = F::<N>::splat(0.0);
    let m1 = zero * s1 + w1 * s2;
    let m2 = w2 * s1 + zero * s2;
    let v = (m1 + m2) * 0.5;
    let dtv = F::<N>::splat(dt);
    let (dx, dy, da) = (v * cos, v * sin, m2 - m1);
    if f.euler {
        (dtv.mul_add(dx, x), dtv.mul_add(dy, y), dtv.mul_add(da, a))
    } else {
        (x + dtv * dx, y + dtv * dy, a + dtv * da)
    }
}

/// Each lane's `(sin, cos)` from the platform's libm.
#[inline(never)]
fn libm_sin_cos<const N: usize>(a: F<N>) -> (F<N>, F<N>) {
    let (mut s, mut c) = (a, a);
    for i in 0..N {
        (s.0[i], c.0[i]) = a.0[i].sin_cos();
    }
    (s, c)
}

/// Writes the outcome of lane `i` and marks it idle if its trajectory is over:
/// budget spent, success with [`Stop::Early`], a non-finite state, or provably
/// nothing left to gain ([`bound`]).
#[inline(always)]
fn retire_lane<const N: usize>(job: &Job, lanes: &mut Lanes<N>, i: usize, out: &mut [Outcome]) {
    let p = &job.params;
    let qmin = lanes.qmin.0[i];
    let success = lanes.succeeded[i];
    let (x, y, a) = (lanes.x.0[i], lanes.y.0[i], lanes.a.0[i]);
    let left = p.steps - lanes.done[i];
    let finished = left == 0
        || (job.stop == Stop::Early && success)
        || !(x.is_finite() && y.is_finite() && a.is_finite())
        || job.prune && {
            // Not closer than the minimum so far: neither the minimum nor success can change.
            lanes.reach[i].unreachable((x * x + y * y).sqrt(), left as u64, qmin.sqrt())
        };
    if finished {
        out[lanes.item[i]] = Outcome {
            min_distance: qmin.sqrt(),
            success,
            steps_executed: lanes.done[i],
        };
        lanes.item[i] = usize::MAX;
        lanes.x.0[i] = IDLE.x;
        lanes.y.0[i] = IDLE.y;
        lanes.a.0[i] = IDLE.a;
        lanes.w1.0[i] = 0.0;
        lanes.w2.0[i] = 0.0;
        lanes.qmin.0[i] = f64::INFINITY;
    }
}
