//! The wire between coordinator, workers and `coordctl`: the `goodbody.v1` protocol
//! (compiled here, and only here), and the pieces both ends of a connection share —
//! the channel with its TLS setup and bearer token (`channel`), the provenance a worker
//! announces and attaches to its results (`provenance`), the lease one grants and the
//! other runs (`lease`), each with its protobuf conversion, and the log target both ends
//! write the fault tests' history to ([`HISTORY`]). Process setup (flags, logging,
//! signals) is the `goodbody-process` crate's, above this one.
//!
//! Why one crate: these pieces were written twice, once for the worker and once for the
//! coordinator's tools, and the copies drifted. Protobuf types appear outside this crate
//! only in the coordinator's conversion module and request plumbing and in the worker's
//! `rpc` client.

pub mod channel;
pub mod lease;
pub mod provenance;

/// The log target of the fault tests' history, on both ends of a connection (debug
/// level: free unless asked for, e.g. `GOODBODY_LOG=info,goodbody::history=debug`). The
/// coordinator logs each lease granted with the checkpoint it carries, each result
/// stored, repeated or fenced and each checkpoint stored, before answering; a worker each
/// lease taken with the checkpoint it resumes from, each result accepted or refused, each
/// checkpoint acknowledged. `tests/harness/history.rs` proves its invariants over them.
pub const HISTORY: &str = "goodbody::history";

/// Protocol version a worker announces at registration; the coordinator refuses others.
/// Version 2 made phases, grouping and release reasons enums and renamed `slots` to
/// `threads` and the lease's `job_key` to `identity`. Version 3 added the registration's
/// `worker_secret`, which every lease RPC carries.
pub const PROTOCOL_VERSION: u32 = 3;

/// Generated messages and services of package `goodbody.v1`.
#[allow(missing_docs, clippy::all)]
pub mod v1 {
    tonic::include_proto!("goodbody.v1");
}
