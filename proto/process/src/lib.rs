//! What every goodbody process sets up the same way — the `worker`, the `coordinator`
//! and `coordctl`: the shared flags (`flags`), the token read from a file or the
//! environment (`token`), logging (`logging`) and the stop signal (`signals`).
//!
//! Why its own crate: it is process setup, not the wire. The protocol crate below it
//! (`goodbody-proto`) holds only what both ends of a connection share, and needs no
//! command-line parser, logger or signal handler to be linked.

pub mod flags;
pub mod logging;
pub mod signals;
pub mod token;
