//! Checking the shared token: both the gRPC interceptor (`server.rs`) and the dashboard's
//! gate (`dashboard/auth.rs`) compare what a client sent with the token, and do it in
//! time that does not depend on where the two first differ, so that timing a wrong
//! guess tells nothing about the right one. Also the one source of random secrets
//! (dashboard sessions, `coordctl run`'s per-run token).

use std::io::Read;

/// A fresh secret of 256 bits from the kernel's random source, as 64 hex digits.
pub fn random_secret() -> std::io::Result<String> {
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Compares two byte strings in time that depends only on their lengths.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_time_comparison_is_equality() {
        assert!(constant_time_eq(b"Bearer abc", b"Bearer abc"));
        assert!(!constant_time_eq(b"Bearer abc", b"Bearer abd"));
        assert!(!constant_time_eq(b"Bearer abc", b"Bearer ab"));
        assert!(constant_time_eq(b"", b""));
    }
}
