//! Which simulator scores trajectories — the SIMD kernel or the scalar reference — and
//! in which arithmetic: one choice for sweeps, training and co-optimization alike (it
//! lived in `sweep.rs`, but a training run's candidates are scored through it too).

use serde::{Deserialize, Serialize};

use crate::arithmetic::Arithmetic;
use crate::error::SpecError;
use crate::kernel::{self, Trajectory};
use crate::sim::{self, Design, Policy, SimParams, Stop, ENVIRONMENTS};

/// Which simulator computes a sweep, a training run's candidates or a co-optimization's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Engine {
    /// The batched SIMD kernel of [`crate::kernel`] (the default).
    #[default]
    Fast,
    /// The scalar reference of [`crate::sim`], one trajectory at a time. Same sine and
    /// cosine as the kernel ([`crate::trig`]), so it gives the fast engine's bits.
    Reference,
    /// The kernel's lanes with the platform libm's sine/cosine.
    FastLibm,
    /// The scalar reference with the platform libm's sine/cosine: what the model gives
    /// with another (equally accurate) sine; `fast-libm` reproduces it bit for bit.
    ReferenceLibm,
    /// The kernel's lanes in the paper's reference code's order of operations, with
    /// Julia's sine/cosine ([`crate::julia_order`]): an attempt at the reference's bits.
    JuliaOrder,
    /// The scalar form of `julia-order`, one trajectory at a time; the same bits.
    ReferenceJuliaOrder,
}

impl Engine {
    /// Every engine.
    pub const ALL: [Engine; 6] = [
        Engine::Fast,
        Engine::Reference,
        Engine::FastLibm,
        Engine::ReferenceLibm,
        Engine::JuliaOrder,
        Engine::ReferenceJuliaOrder,
    ];

    /// The engine's name.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Fast => "fast",
            Engine::Reference => "reference",
            Engine::FastLibm => "fast-libm",
            Engine::ReferenceLibm => "reference-libm",
            Engine::JuliaOrder => "julia-order",
            Engine::ReferenceJuliaOrder => "reference-julia-order",
        }
    }

    /// Parses an engine name (one of [`Engine::ALL`]'s names).
    pub fn parse(name: &str) -> Result<Self, SpecError> {
        <Self as crate::names::Named>::parse(name)
    }

    /// The engine with the same arithmetic and the other simulator (kernel ↔ scalar).
    pub fn counterpart(self) -> Self {
        match self {
            Engine::Fast => Engine::Reference,
            Engine::Reference => Engine::Fast,
            Engine::FastLibm => Engine::ReferenceLibm,
            Engine::ReferenceLibm => Engine::FastLibm,
            Engine::JuliaOrder => Engine::ReferenceJuliaOrder,
            Engine::ReferenceJuliaOrder => Engine::JuliaOrder,
        }
    }

    /// Whether the engine is a scalar one (one trajectory at a time) rather than the kernel.
    pub fn is_scalar(self) -> bool {
        matches!(
            self,
            Engine::Reference | Engine::ReferenceLibm | Engine::ReferenceJuliaOrder
        )
    }

    /// The instruction set a kernel engine runs with here (the best this CPU has), or
    /// None for a scalar engine.
    pub fn kernel_isa(self) -> Option<kernel::Isa> {
        (!self.is_scalar()).then(kernel::Isa::detect)
    }

    /// The arithmetic of the engine's Euler step.
    pub fn arithmetic(self) -> Arithmetic {
        match self {
            Engine::Fast | Engine::Reference => Arithmetic::Goodbody,
            Engine::FastLibm | Engine::ReferenceLibm => Arithmetic::Libm,
            Engine::JuliaOrder | Engine::ReferenceJuliaOrder => {
                Arithmetic::Julia(crate::julia_order::Fusion::REFERENCE)
            }
        }
    }

    /// Many candidates of one body, four trajectories each, appended to `out` in the
    /// order of `policies`. The kernel engines run all `4 × policies.len()` trajectories
    /// as one batch of the kernel built for `isa` (lane groups sized to it, refilled as
    /// trajectories end); the scalar engines score them one by one. Every candidate's
    /// outcomes are the bits it gets when scored alone (a kernel lane's outcome depends
    /// on its trajectory only), and engines that share an arithmetic give the same bits.
    pub fn score_policies(
        self,
        isa: kernel::Isa,
        design: &Design,
        policies: &[Policy],
        params: &SimParams,
        stop: Stop,
        out: &mut Vec<[sim::Outcome; ENVIRONMENTS]>,
    ) {
        let starts = params.start_states();
        if self.is_scalar() {
            let arithmetic = self.arithmetic();
            out.extend(policies.iter().map(|policy| {
                starts.map(|start| arithmetic.simulate(design, policy, start, params, stop))
            }));
            return;
        }
        let items: Vec<Trajectory> = policies
            .iter()
            .flat_map(|policy| {
                starts.map(|start| Trajectory {
                    policy: *policy,
                    start,
                })
            })
            .collect();
        let mut outcomes = vec![UNSET; items.len()];
        let opts = kernel::Options {
            isa,
            arithmetic: self.arithmetic(),
            ..kernel::Options::default()
        };
        kernel::simulate_batch_opts(opts, design, params, stop, &items, &mut outcomes);
        out.extend(
            outcomes
                .chunks_exact(ENVIRONMENTS)
                .map(|c| [c[0], c[1], c[2], c[3]]),
        );
    }
}

/// An outcome slot before the kernel fills it.
pub(crate) const UNSET: sim::Outcome = sim::Outcome {
    min_distance: f64::INFINITY,
    success: false,
    steps_executed: 0,
};

crate::names::named!(Engine, "engine");
