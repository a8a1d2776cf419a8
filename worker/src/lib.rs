//! The goodbody worker: a stateless process that pulls leases from the coordinator,
//! runs their jobs, and reports heartbeats, checkpoints and
//! results back.
//!
//! `lifecycle` holds the worker's state and its events, free of I/O; `session` drives
//! it over the network on Tokio's clock; `runner` starts a leased job and `pool` runs the
//! computing ones on a fixed set of threads, several per thread in a cohort; `control`
//! is what a running job and the session tell each other;
//! `rpc` is the client of the `Worker` service; `build_info` names the build;
//! `calibration` times the kernel's builds at start, so each batch runs on the fastest.

pub mod build_info;
pub mod calibration;
pub mod control;
pub mod lifecycle;
pub mod pool;
pub mod rpc;
pub mod runner;
pub mod session;

pub use lifecycle::ExitReason;
pub use session::{run, run_on, WorkerConfig};
