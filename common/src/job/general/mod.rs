//! The jobs of the general model (issue 19): a design's sweep ([`sweep`]), a policy's
//! training ([`training`]) and a body's co-optimization with its policy ([`coopt`]) under a [`crate::general::Model`] of `K` environments and `N`
//! sensors. The paper's model keeps its own jobs, whose stored forms and checkpoints they
//! leave untouched (these are appended variants of the job enums).

pub mod coopt;
pub mod sweep;
pub mod training;

pub use coopt::{GeneralCooptJob, GeneralCooptOutput, GeneralCooptSpec};
pub use sweep::{GeneralSweepOutput, GeneralSweepSpec, GeneralSweepState};
pub use training::{
    GeneralTrainingJob, GeneralTrainingOutput, GeneralTrainingResult, GeneralTrainingSpec,
};
