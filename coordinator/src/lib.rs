//! The goodbody coordinator: the gRPC services over one SQLite store, the lease rules,
//! the server that runs them, and the web dashboard over the same store. It knows
//! nothing of workers' insides, plotting or progress bars: `coordctl` (its own package, `coordinator/coordctl/`) and the worker
//! build on it and on the wire crate (`goodbody-proto`).

pub mod connections;
pub mod convert;
pub mod credentials;
pub mod dashboard;
pub mod digest;
pub mod error;
pub mod http;
pub mod ids;
pub mod lease;
pub mod limits;
pub mod metrics;
pub mod millis;
pub mod records;
pub mod server;
pub mod service;
pub mod slurm;
pub mod stall;
pub mod states;
pub mod store;
pub mod tls;
pub mod token;
