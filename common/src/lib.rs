//! goodbody's science core: the phototaxis simulator, the exhaustive design sweep and
//! its metrics.
//!
//! Everything here is pure computation: no I/O, no async, no clocks. Every result is
//! a deterministic function of its inputs, whatever the thread count.

pub mod analysis;
pub mod arithmetic;
pub mod attempt;
pub mod campaign;
pub mod checkpoint;
pub mod dtw;
pub mod engine;
pub mod error;
pub mod general;
pub mod job;
pub mod julia_order;
pub mod kernel;
pub mod lanes;
pub mod math;
pub mod names;
pub mod optim;
pub mod rng;
pub mod sim;
pub mod stats;
pub mod sweep;
pub mod trig;

pub use error::SpecError;
