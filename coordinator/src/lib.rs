//! The goodbody coordinator crate: the gRPC coordinator with its SQLite store, and
//! the `coordctl` command line.

pub mod cli;
pub mod error;
pub mod lease;
pub mod local;
pub mod records;
pub mod store;
