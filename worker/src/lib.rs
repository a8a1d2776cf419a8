//! The goodbody worker: a stateless process that pulls leases from the coordinator,
//! runs their jobs on threads of their own, and reports heartbeats, checkpoints and
//! results back.

pub mod flags;
pub mod rpc;
pub mod runner;
pub mod session;

pub use session::{run, ExitReason, WorkerConfig};
