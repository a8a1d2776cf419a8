//! The goodbody worker: a stateless process that pulls leases from the coordinator,
//! runs their jobs on threads of their own, and reports heartbeats, checkpoints and
//! results back.
//!
//! `lifecycle` holds the worker's state and its events, free of I/O; `session` drives
//! it over the network on Tokio's clock; `runner` runs one job on its own OS thread;
//! `rpc` is the client of the `Worker` service; `build_info` names the build;
//! `calibration` times the kernel's builds at start, so each batch runs on the fastest.

pub mod build_info;
pub mod calibration;
pub mod lifecycle;
pub mod rpc;
pub mod runner;
pub mod session;

pub use lifecycle::ExitReason;
pub use session::{run, run_on, WorkerConfig};
