//! Versioned checkpoint encoding: a magic tag, a format version, a kind and a
//! postcard-encoded payload. Decoding never panics on bad bytes.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Magic bytes at the start of every checkpoint.
pub const MAGIC: &[u8; 4] = b"GBCK";
/// Current checkpoint format version.
pub const VERSION: u16 = 1;
/// Largest checkpoint accepted, in bytes.
pub const MAX_BYTES: usize = 64 << 20;

/// A checkpoint's digest as the store keeps it and the fault tests' history records it:
/// 16 hex digits of its stable hash, or `none` for no checkpoint (a fresh start).
pub fn digest(data: &[u8]) -> String {
    if data.is_empty() {
        "none".into()
    } else {
        format!("{:016x}", crate::rng::stable_hash(data))
    }
}

/// Why checkpoint bytes could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CheckpointError {
    /// The bytes do not start with the magic tag.
    #[error("not a goodbody checkpoint (bad magic)")]
    BadMagic,
    /// The format version is not this build's.
    #[error(
        "checkpoint format version {found} is not supported (this build reads version {VERSION})"
    )]
    Version {
        /// The version found.
        found: u16,
    },
    /// The checkpoint is for another kind of job.
    #[error("checkpoint is for a '{found}' job, expected '{expected}'")]
    Kind {
        /// The kind found.
        found: String,
        /// The kind expected.
        expected: String,
    },
    /// Too large to be a real checkpoint.
    #[error("checkpoint of {0} bytes exceeds the {MAX_BYTES}-byte limit")]
    TooLarge(usize),
    /// The payload is malformed.
    #[error("checkpoint payload is corrupt: {0}")]
    Corrupt(String),
}

#[derive(Serialize, Deserialize)]
struct Envelope<'a> {
    kind: &'a str,
    #[serde(borrow)]
    payload: &'a [u8],
}

/// Encodes a job state as a checkpoint of the given kind.
pub fn encode<T: Serialize>(kind: &str, state: &T) -> Vec<u8> {
    let payload =
        postcard::to_allocvec(state).expect("serialising an in-memory job state cannot fail");
    let mut out = Vec::with_capacity(payload.len() + 16);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend(
        postcard::to_allocvec(&Envelope {
            kind,
            payload: &payload,
        })
        .expect("envelope"),
    );
    out
}

/// Decodes a checkpoint, checking magic, version and kind.
pub fn decode<T: DeserializeOwned>(kind: &str, bytes: &[u8]) -> Result<T, CheckpointError> {
    if bytes.len() > MAX_BYTES {
        return Err(CheckpointError::TooLarge(bytes.len()));
    }
    if bytes.len() < 6 || &bytes[..4] != MAGIC {
        return Err(CheckpointError::BadMagic);
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if version != VERSION {
        return Err(CheckpointError::Version { found: version });
    }
    let env: Envelope =
        postcard::from_bytes(&bytes[6..]).map_err(|e| CheckpointError::Corrupt(e.to_string()))?;
    if env.kind != kind {
        return Err(CheckpointError::Kind {
            found: env.kind.to_string(),
            expected: kind.to_string(),
        });
    }
    postcard::from_bytes(env.payload).map_err(|e| CheckpointError::Corrupt(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_garbage_without_panicking() {
        let state = (
            vec![1.5f64, f64::NAN, f64::INFINITY],
            7u64,
            Some("x".to_string()),
        );
        let bytes = encode("test", &state);
        let back: (Vec<f64>, u64, Option<String>) = decode("test", &bytes).unwrap();
        assert_eq!(back.0[0], 1.5);
        assert!(back.0[1].is_nan());
        assert_eq!(back.0[2], f64::INFINITY);
        assert!(matches!(
            decode::<u64>("other", &bytes),
            Err(CheckpointError::Kind { .. })
        ));
        assert_eq!(
            decode::<u64>("test", b"nope"),
            Err(CheckpointError::BadMagic)
        );
        let mut v = bytes.clone();
        v[4] = 9;
        assert!(matches!(
            decode::<u64>("test", &v),
            Err(CheckpointError::Version { found: 9 })
        ));
        for cut in 0..bytes.len() {
            let _ = decode::<(Vec<f64>, u64, Option<String>)>("test", &bytes[..cut]);
        }
        let mut r = crate::rng::Rng::seed(1);
        for _ in 0..2000 {
            let mut g = bytes.clone();
            let i = r.below(g.len());
            g[i] = r.next_u64() as u8;
            let _ = decode::<(Vec<f64>, u64, Option<String>)>("test", &g);
        }
    }
}
