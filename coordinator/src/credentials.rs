//! Each worker registration's secret (issue 28, finding 7: with the campaign token,
//! anyone could send `Fail` or `Complete` for another worker's `worker_id` and
//! `lease_id`, both small sequential numbers, and fail its job).
//!
//! `Register` answers with 256 random bits; every lease RPC carries them beside its
//! `worker_id`. The database keeps only their SHA-256, so a copy of the file (a backup,
//! an export) does not let anyone act as a worker. The digests of workers seen since
//! start-up are kept in memory; after a restart each is read once from the store, so a
//! worker keeps its registration across coordinator restarts. Comparison takes the same
//! time whatever the secret.

use std::collections::HashMap;
use std::sync::Mutex;

use crate::error::{CoordError, CoordResult};
use crate::ids::WorkerId;
use crate::store::Store;

/// A new registration's secret and the digest the store keeps of it.
pub struct Issued {
    /// The secret (64 hex digits), sent once, to the worker.
    pub secret: String,
    /// Its SHA-256, hex.
    pub sha256: String,
}

/// Issues a fresh secret.
pub fn issue() -> CoordResult<Issued> {
    let secret = crate::token::random_secret()
        .map_err(|e| CoordError::Internal(format!("no random secret: {e}")))?;
    let sha256 = sha256_hex(&secret);
    Ok(Issued { secret, sha256 })
}

/// The SHA-256 of `secret`, hex.
fn sha256_hex(secret: &str) -> String {
    crate::digest::sha256_hex(secret.as_bytes())
}

/// The digests of the registrations seen, by worker id.
#[derive(Debug, Default)]
pub struct Credentials {
    known: Mutex<HashMap<WorkerId, String>>,
}

impl Credentials {
    /// Remembers a registration just stored.
    pub fn remember(&self, worker_id: WorkerId, sha256: String) {
        self.lock().insert(worker_id, sha256);
    }

    /// Checks that `secret` is `worker_id`'s: an unknown worker is `NotFound` (so a
    /// worker whose registration is gone registers again), a wrong or missing secret
    /// is `Unauthenticated`.
    pub async fn check(&self, store: &Store, worker_id: WorkerId, secret: &str) -> CoordResult<()> {
        let known = self.lock().get(&worker_id).cloned();
        let expected = match known {
            Some(d) => d,
            None => match store.worker_secret_sha256(worker_id).await? {
                None => return Err(CoordError::NotFound(format!("worker {worker_id}"))),
                Some(None) => return Err(CoordError::WorkerSecret {
                    worker_id,
                    why: "was registered before workers had secrets; restart it to register again",
                }),
                Some(Some(d)) => {
                    self.remember(worker_id, d.clone());
                    d
                }
            },
        };
        if secret.is_empty() {
            return Err(CoordError::WorkerSecret {
                worker_id,
                why: "sent no worker_secret",
            });
        }
        if !crate::token::constant_time_eq(sha256_hex(secret).as_bytes(), expected.as_bytes()) {
            return Err(CoordError::WorkerSecret {
                worker_id,
                why: "sent a worker_secret that is not its registration's",
            });
        }
        Ok(())
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<WorkerId, String>> {
        self.known
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_are_fresh_and_their_digest_is_sha256() {
        let a = issue().unwrap();
        let b = issue().unwrap();
        assert_ne!(a.secret, b.secret);
        assert_eq!(a.secret.len(), 64);
        assert_eq!(
            sha256_hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        assert_eq!(a.sha256, sha256_hex(&a.secret));
    }
}
