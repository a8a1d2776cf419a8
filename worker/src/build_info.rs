//! What this build was made from (`build.rs` records it at compile time): what every
//! result's provenance names as its build, and what a report records of the program
//! that wrote it.

use serde::Serialize;

/// The build of this program.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BuildInfo {
    /// The package version.
    pub version: &'static str,
    /// The git commit built, or "unknown" outside a checkout.
    pub commit: &'static str,
    /// Whether tracked files differed from that commit.
    pub dirty: bool,
    /// SHA-256 of `Cargo.lock`, in hex.
    pub cargo_lock_sha256: &'static str,
    /// `rustc --version` of the compiler.
    pub rustc: &'static str,
}

/// This program's build.
pub const BUILD: BuildInfo = BuildInfo {
    version: env!("CARGO_PKG_VERSION"),
    commit: env!("GOODBODY_GIT_COMMIT"),
    dirty: matches!(env!("GOODBODY_GIT_DIRTY").as_bytes(), b"true"),
    cargo_lock_sha256: env!("GOODBODY_CARGO_LOCK_SHA256"),
    rustc: env!("GOODBODY_RUSTC_VERSION"),
};

impl BuildInfo {
    /// The build as results name it: `goodbody VERSION COMMIT12`, `+dirty` when the
    /// tree had changes.
    pub fn id(&self) -> String {
        let short = self.commit.get(..12).unwrap_or(self.commit);
        let dirty = if self.dirty { "+dirty" } else { "" };
        format!("goodbody {} {short}{dirty}", self.version)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_build_names_its_version_commit_and_compiler() {
        let id = BUILD.id();
        assert!(id.starts_with(&format!("goodbody {} ", env!("CARGO_PKG_VERSION"))));
        assert!(BUILD.rustc.starts_with("rustc "), "{}", BUILD.rustc);
        // Built from this repository's checkout: a 40-digit commit and a lock hash.
        assert_eq!(BUILD.commit.len(), 40, "{}", BUILD.commit);
        assert!(BUILD.commit.bytes().all(|b| b.is_ascii_hexdigit()));
        assert_eq!(BUILD.cargo_lock_sha256.len(), 64);
        assert!(id.ends_with("+dirty") == BUILD.dirty);
    }
}
