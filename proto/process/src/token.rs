//! The shared token as a process reads it: from a file it alone may read, or from the
//! environment; and the longer one a server guards itself with.

use std::path::Path;

/// The fewest characters a token a server accepts may have: 22 characters of base64
/// carry 128 bits (`head -c 32 /dev/urandom | base64` makes 44).
pub const MIN_TOKEN_CHARS: usize = 22;

/// The token a server guards itself with ([`read_token`]), refused when shorter than
/// [`MIN_TOKEN_CHARS`]: a guessable token would make every other guard moot.
pub fn read_serving_token(token_file: Option<&Path>) -> anyhow::Result<Option<String>> {
    let token = read_token(token_file)?;
    if let Some(t) = &token {
        anyhow::ensure!(
            t.chars().count() >= MIN_TOKEN_CHARS,
            "the token has {} characters; a server needs at least {MIN_TOKEN_CHARS} (128 bits as base64): make one with `head -c 32 /dev/urandom | base64 > token && chmod 600 token`",
            t.chars().count()
        );
    }
    Ok(token)
}

/// The shared token: from `--token-file`, else the file named by `GOODBODY_TOKEN_FILE`,
/// else `GOODBODY_TOKEN`; `None` when none is set. A token file that its group or
/// others may read is refused (as ssh refuses such a key): the token is the campaign's
/// admin credential.
pub fn read_token(token_file: Option<&Path>) -> anyhow::Result<Option<String>> {
    let from_file = |path: &Path, what: &str| -> anyhow::Result<Option<String>> {
        let t = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{what} {}: {e}", path.display()))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(path)
                .map_err(|e| anyhow::anyhow!("{what} {}: {e}", path.display()))?
                .permissions()
                .mode();
            anyhow::ensure!(
                mode & 0o044 == 0,
                "{what} {} can be read by its group or others (mode {:04o}); the token is the campaign's credential: chmod 600 {}",
                path.display(),
                mode & 0o7777,
                path.display()
            );
        }
        let t = t.trim().to_string();
        anyhow::ensure!(!t.is_empty(), "{what} {} is empty", path.display());
        anyhow::ensure!(
            t.chars().all(|c| c.is_ascii_graphic()),
            "{what} {}: the token must be printable ASCII without spaces",
            path.display()
        );
        Ok(Some(t))
    };
    if let Some(path) = token_file {
        return from_file(path, "--token-file");
    }
    if let Ok(path) = std::env::var("GOODBODY_TOKEN_FILE") {
        if !path.is_empty() {
            return from_file(Path::new(&path), "GOODBODY_TOKEN_FILE");
        }
    }
    Ok(std::env::var("GOODBODY_TOKEN")
        .ok()
        .filter(|t| !t.is_empty()))
}
