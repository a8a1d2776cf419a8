//! The flags and process setup every binary shares (`worker`, `coordinator`,
//! `coordctl`): how to reach a coordinator, the shared token, durations, and logging.
//!
//! A flag on the command line always wins over an environment default; the
//! environment is read here, not by clap, so that `--db` (which names no coordinator)
//! wins over `GOODBODY_COORDINATOR` too.

use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::Args;
use tonic::transport::Channel;

use crate::channel::{self, BearerToken};

/// How to reach a coordinator.
#[derive(Debug, Args, Clone, Default)]
pub struct ConnArgs {
    /// Coordinator URL, e.g. http://127.0.0.1:50051 [env: GOODBODY_COORDINATOR, used only
    /// when no flag names another source].
    #[arg(long)]
    pub coordinator: Option<String>,
    /// File holding the shared token (else GOODBODY_TOKEN_FILE, else GOODBODY_TOKEN).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// PEM CA certificate to trust when the coordinator uses TLS.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
}

impl ConnArgs {
    /// The coordinator's URL: `--coordinator`, else `GOODBODY_COORDINATOR`.
    pub fn url(&self) -> Option<String> {
        self.coordinator.clone().or_else(|| {
            std::env::var("GOODBODY_COORDINATOR")
                .ok()
                .filter(|u| !u.is_empty())
        })
    }

    /// The token, from `--token-file` or the environment ([`read_token`]).
    pub fn token(&self) -> anyhow::Result<Option<String>> {
        read_token(self.token_file.as_deref())
    }

    /// The CA certificate of `--tls-ca`, read.
    pub fn tls_ca_pem(&self) -> anyhow::Result<Option<Vec<u8>>> {
        self.tls_ca
            .as_ref()
            .map(|p| std::fs::read(p).map_err(|e| anyhow::anyhow!("--tls-ca {}: {e}", p.display())))
            .transpose()
    }

    /// A channel to the coordinator at `url` and the interceptor carrying the token.
    pub fn connect(&self, url: &str) -> anyhow::Result<(Channel, BearerToken)> {
        let channel = channel::channel(url, self.tls_ca_pem()?.as_deref())?;
        Ok((channel, BearerToken::new(self.token()?.as_deref())?))
    }
}

/// Parses `90`, `90s`, `500ms`, `45m`, `12h`, `1d`.
pub fn parse_duration(s: &str) -> Result<Duration, String> {
    let s = s.trim();
    let split = s
        .find(|c: char| !c.is_ascii_digit() && c != '.')
        .unwrap_or(s.len());
    let (num, unit) = s.split_at(split);
    let v: f64 = num
        .parse()
        .map_err(|_| format!("'{s}' is not a duration (e.g. 90s, 45m, 12h)"))?;
    let secs = match unit {
        "" | "s" => v,
        "ms" => v / 1000.0,
        "m" => v * 60.0,
        "h" => v * 3600.0,
        "d" => v * 86400.0,
        _ => {
            return Err(format!(
                "unknown duration unit '{unit}' in '{s}' (use ms, s, m, h or d)"
            ))
        }
    };
    if !(secs.is_finite() && secs > 0.0 && secs < 1e9) {
        return Err(format!("'{s}' must be a positive duration"));
    }
    Ok(Duration::from_secs_f64(secs))
}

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

/// The log target of the fault tests' history, on both ends of a connection (debug
/// level: free unless asked for, e.g. `GOODBODY_LOG=info,goodbody::history=debug`). The
/// coordinator logs each lease granted with the checkpoint it carries, each result
/// stored, repeated or fenced and each checkpoint stored, before answering; a worker each
/// lease taken with the checkpoint it resumes from, each result accepted or refused, each
/// checkpoint acknowledged. `tests/history.rs` proves its invariants over them.
pub const HISTORY: &str = "goodbody::history";

/// Logs to standard error, filtered by `GOODBODY_LOG` (default `default_level`), in
/// colour only when standard error is a terminal and `NO_COLOR` is unset or empty
/// (<https://no-color.org>): logs redirected to files (SLURM's `%A_%a.out`) stay plain text.
pub fn init_logging(default_level: &str) {
    use std::io::IsTerminal;
    let colour =
        std::io::stderr().is_terminal() && wants_colour(std::env::var_os("NO_COLOR").as_deref());
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("GOODBODY_LOG")
                .unwrap_or_else(|_| default_level.into()),
        )
        .with_ansi(colour)
        .with_writer(std::io::stderr)
        .init();
}

/// Resolves at the first SIGTERM or SIGINT (the one stop signal of every binary: SLURM
/// preemption, `scancel`, Ctrl-C). Logs which arrived.
pub async fn stop_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    match (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) {
        (Ok(mut term), Ok(mut int)) => tokio::select! {
            _ = term.recv() => tracing::info!("SIGTERM"),
            _ = int.recv() => tracing::info!("SIGINT"),
        },
        // Without signal handlers the process cannot be stopped gracefully; run until killed.
        _ => std::future::pending().await,
    }
}

/// Whether a terminal may get colour, given `NO_COLOR`'s value.
fn wants_colour(no_color: Option<&std::ffi::OsStr>) -> bool {
    no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_color_set_to_anything_turns_colour_off() {
        assert!(wants_colour(None));
        assert!(wants_colour(Some("".as_ref())));
        assert!(!wants_colour(Some("1".as_ref())));
    }

    #[test]
    fn durations_parse_with_units_and_refuse_nonsense() {
        assert_eq!(parse_duration("90").unwrap(), Duration::from_secs(90));
        assert_eq!(parse_duration("500ms").unwrap(), Duration::from_millis(500));
        assert_eq!(parse_duration("2m").unwrap(), Duration::from_secs(120));
        assert_eq!(parse_duration("1.5h").unwrap(), Duration::from_secs(5400));
        assert!(parse_duration("0s").is_err());
        assert!(parse_duration("-3s").is_err());
        assert!(parse_duration("3 weeks").is_err());
        assert!(parse_duration("").is_err());
    }
}
