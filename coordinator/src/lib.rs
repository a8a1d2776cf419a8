//! The goodbody coordinator crate: the gRPC coordinator with its SQLite store, and
//! the `coordctl` command line.

pub mod bench;
pub mod cli;
pub mod client;
pub mod convert;
pub mod ctl;
pub mod embedded;
pub mod error;
pub mod export;
pub mod lease;
pub mod local;
pub mod metrics;
pub mod records;
pub mod report;
pub mod server;
pub mod service;
pub mod store;
pub mod verify;
