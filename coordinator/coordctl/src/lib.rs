//! `coordctl`, goodbody's control tool, as a library its binary and tests share: the
//! command line (`commands/`, one file per subcommand with its arguments next to its
//! handler), the one output abstraction (`output`), the campaign data source — a
//! coordinator over gRPC or a database file (`source`), the result tables (`tables`),
//! the report (`report/`), a results folder's `manifest` and its RO-Crate (`ro_crate`), auto-allocation of SLURM workers (`allocation/`), and the one-process campaign run (`commands/run.rs`), which
//! assembles an in-process coordinator and local workers at this edge (Ballista's
//! standalone mode) so neither service crate knows of the other.

pub mod allocation;
pub mod args;
pub mod commands;
pub mod gather;
pub mod manifest;
pub mod output;
pub mod reuse;
pub mod ro_crate;
pub mod source;
