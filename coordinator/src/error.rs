//! The coordinator's error type and its one mapping to `tonic::Status`.

use thiserror::Error;

use crate::lease::Fenced;

/// Everything that can go wrong handling a request.
#[derive(Debug, Error)]
pub enum CoordError {
    /// The request is malformed or names impossible values.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A lease may not act on its job (fencing).
    #[error("lease {lease}: {reason}")]
    Fenced {
        /// The lease the request named (a result, checkpoint, heartbeat or release).
        lease: crate::ids::LeaseId,
        /// Why.
        reason: Fenced,
    },
    /// The request conflicts with stored state.
    #[error("{0}")]
    FailedPrecondition(String),
    /// A named thing does not exist.
    #[error("not found: {0}")]
    NotFound(String),
    /// Missing or wrong credentials.
    #[error("missing or invalid token")]
    Unauthenticated,
    /// A lease RPC did not carry its worker's registration secret.
    #[error("worker {worker_id} {why}")]
    WorkerSecret {
        /// The worker the request named.
        worker_id: crate::ids::WorkerId,
        /// What was wrong.
        why: &'static str,
    },
    /// Too many wrong tokens came from the caller's address lately (`token::Guesses`).
    #[error("too many wrong tokens from this address; try again in a second")]
    TooManyGuesses,
    /// The worker speaks another protocol version.
    #[error("protocol version {found} is not supported (coordinator speaks {expected})")]
    Protocol {
        /// The worker's version.
        found: u32,
        /// Ours.
        expected: u32,
    },
    /// The disk under the database is nearly full: nothing that adds data is accepted.
    #[error(
        "the disk under the database has {} MiB free, below the coordinator's --min-free-mb {}: new work and results are refused until space is freed (nothing already acknowledged is lost; workers keep their results and retry)",
        free >> 20,
        min >> 20
    )]
    DiskFull {
        /// Bytes free.
        free: u64,
        /// The floor.
        min: u64,
    },
    /// The replica on the shared filesystem could not be written (or another
    /// coordinator took it over): nothing is acknowledged until it is.
    #[error("the replica could not be written ({0}); nothing is acknowledged until it is (workers keep their results and retry)")]
    Replica(String),
    /// The database failed.
    #[error("store error: {0}")]
    Store(#[from] sqlx::Error),
    /// Anything else.
    #[error("internal error: {0}")]
    Internal(String),
}

impl From<CoordError> for tonic::Status {
    fn from(e: CoordError) -> Self {
        let msg = e.to_string();
        match e {
            CoordError::InvalidArgument(_) => tonic::Status::invalid_argument(msg),
            CoordError::Fenced { .. }
            | CoordError::FailedPrecondition(_)
            | CoordError::Protocol { .. } => tonic::Status::failed_precondition(msg),
            CoordError::NotFound(_) => tonic::Status::not_found(msg),
            CoordError::DiskFull { .. } | CoordError::TooManyGuesses => {
                tonic::Status::resource_exhausted(msg)
            }
            CoordError::Unauthenticated | CoordError::WorkerSecret { .. } => {
                tonic::Status::unauthenticated(msg)
            }
            CoordError::Replica(_) => tonic::Status::unavailable(msg),
            CoordError::Store(_) | CoordError::Internal(_) => tonic::Status::internal(msg),
        }
    }
}

/// Result alias of the coordinator.
pub type CoordResult<T> = Result<T, CoordError>;
