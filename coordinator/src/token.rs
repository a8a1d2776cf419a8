//! Checking the shared token: both the gRPC interceptor (`server.rs`) and the dashboard's
//! gate (`dashboard/auth.rs`) compare what a client sent with the token, and do it in
//! time that does not depend on where the two first differ, so that timing a wrong
//! guess tells nothing about the right one. Also the one source of random secrets
//! (dashboard sessions, `coordctl run`'s per-run token), and the one brake on guessing
//! ([`Guesses`]), shared by every place a token is checked.

use std::collections::HashMap;
use std::io::Read;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::Instant;

/// Wrong tokens one address may send in a burst before it is slowed down.
pub const GUESS_BURST: f64 = 5.0;
/// Wrong tokens one address may send per second after the burst.
pub const GUESSES_PER_SECOND: f64 = 1.0;
/// Addresses remembered; beyond this the ones back to a full allowance are forgotten.
const MAX_PEERS: usize = 4096;

/// What a token check concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// The token is right.
    Right,
    /// The token is wrong (and counted against its address).
    Wrong,
    /// The address sent too many wrong tokens lately; nothing was compared.
    TooMany,
}

/// The brake on guessing the token, shared by the gRPC interceptor, the dashboard's
/// login and bearer header and the metrics endpoint: each address has an allowance of
/// [`GUESS_BURST`] wrong tokens, refilled at [`GUESSES_PER_SECOND`]; once it is spent,
/// that address's attempts are refused without being compared until it refills. A
/// delay per request did not brake parallel guesses (20 at once took 0.76 s), and a
/// wrong bearer token had none (issue 28, finding 9). An address is the unit because a
/// right token from elsewhere must never be locked out by someone else's guessing.
#[derive(Debug, Default)]
pub struct Guesses {
    by_peer: Mutex<HashMap<Option<IpAddr>, (f64, Instant)>>,
}

impl Guesses {
    /// Checks `given` against `expected` for a request from `peer` (`None` when the
    /// transport has no address), at `now`. A request with no token at all guesses
    /// nothing: it is wrong and not counted.
    pub fn check(
        &self,
        peer: Option<IpAddr>,
        given: &[u8],
        expected: &[u8],
        now: Instant,
    ) -> Check {
        self.check_any(peer, given, &[expected], now)
    }

    /// As [`Guesses::check`], right when `given` is any one of `expected` (the admin
    /// and the dashboard's token); a wrong one counts once.
    pub fn check_any(
        &self,
        peer: Option<IpAddr>,
        given: &[u8],
        expected: &[&[u8]],
        now: Instant,
    ) -> Check {
        if given.is_empty() {
            return Check::Wrong;
        }
        let mut by_peer = self.by_peer.lock().unwrap_or_else(|p| p.into_inner());
        let allowance = by_peer.get(&peer).map_or(GUESS_BURST, |(left, at)| {
            (left + now.saturating_duration_since(*at).as_secs_f64() * GUESSES_PER_SECOND)
                .min(GUESS_BURST)
        });
        if allowance < 1.0 {
            return Check::TooMany;
        }
        // Every candidate is compared, so the time does not say which one matched.
        let right = expected
            .iter()
            .fold(false, |any, e| constant_time_eq(given, e) | any);
        if right {
            return Check::Right;
        }
        if by_peer.len() >= MAX_PEERS {
            by_peer.retain(|_, (left, at)| {
                *left + now.saturating_duration_since(*at).as_secs_f64() * GUESSES_PER_SECOND
                    < GUESS_BURST
            });
        }
        by_peer.insert(peer, (allowance - 1.0, now));
        Check::Wrong
    }
}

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
    use std::time::Duration;

    #[test]
    fn guesses_are_braked_per_address_and_never_lock_out_another() {
        let g = Guesses::default();
        let t0 = Instant::now();
        let a = Some(IpAddr::from([10, 0, 0, 1]));
        let b = Some(IpAddr::from([10, 0, 0, 2]));
        for _ in 0..20 {
            assert_eq!(
                g.check(a, b"", b"right", t0),
                Check::Wrong,
                "no token: not a guess"
            );
        }
        for _ in 0..5 {
            assert_eq!(g.check(a, b"guess", b"right", t0), Check::Wrong);
        }
        // The allowance is spent: neither a wrong nor a right token is compared.
        assert_eq!(g.check(a, b"guess", b"right", t0), Check::TooMany);
        assert_eq!(g.check(a, b"right", b"right", t0), Check::TooMany);
        // Another address is unaffected.
        assert_eq!(g.check(b, b"right", b"right", t0), Check::Right);
        // One guess a second after the burst.
        let t1 = t0 + Duration::from_millis(1000);
        assert_eq!(g.check(a, b"guess", b"right", t1), Check::Wrong);
        assert_eq!(g.check(a, b"guess", b"right", t1), Check::TooMany);
        let t2 = t1 + Duration::from_millis(1000);
        assert_eq!(g.check(a, b"right", b"right", t2), Check::Right);
    }

    #[test]
    fn constant_time_comparison_is_equality() {
        assert!(constant_time_eq(b"Bearer abc", b"Bearer abc"));
        assert!(!constant_time_eq(b"Bearer abc", b"Bearer abd"));
        assert!(!constant_time_eq(b"Bearer abc", b"Bearer ab"));
        assert!(constant_time_eq(b"", b""));
    }
}
