//! The goodbody coordinator crate: the `coordctl` command line and (soon) the gRPC
//! coordinator with its SQLite store.

pub mod cli;
pub mod local;
