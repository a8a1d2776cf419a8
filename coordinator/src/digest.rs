//! SHA-256 in hex, from the `ring` the TLS stack already builds: the digest of a
//! worker's registration secret, of a campaign file in a report's provenance, and of
//! every file a results folder's `MANIFEST` lists.

/// The SHA-256 of `bytes`, 64 lower-case hex digits.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    ring::digest::digest(&ring::digest::SHA256, bytes)
        .as_ref()
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// A job's content key: the SHA-256 of its content (`JobSpec::content`), so that the
/// same key means the same result bits in any campaign or database.
pub fn content_key(
    spec: &goodbody_common::job::JobSpec,
    campaign_seed: u64,
    identity: &str,
) -> String {
    sha256_hex(spec.content(campaign_seed, identity).as_bytes())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_digest_of_abc_is_fips_180_2_s() {
        assert_eq!(
            super::sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
