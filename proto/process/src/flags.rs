//! The flags the binaries share (`worker`, `coordinator`, `coordctl`): how to reach a
//! coordinator, and durations.
//!
//! A flag on the command line always wins over an environment default; the
//! environment is read here, not by clap, so that `--db` (which names no coordinator)
//! wins over `GOODBODY_COORDINATOR` too.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use goodbody_proto::channel::{self, BearerToken};
use tonic::transport::Channel;

use crate::token::read_token;

/// How to reach a coordinator.
#[derive(Debug, Args, Clone, Default)]
pub struct ConnArgs {
    /// Coordinator URL, e.g. http://127.0.0.1:50051 [env: GOODBODY_COORDINATOR, used only
    /// when no flag names another source].
    #[arg(long)]
    pub coordinator: Option<String>,
    /// File holding the coordinator's URL, as `coordinator --publish-url` writes it: read
    /// again every half second, so that a coordinator restarted elsewhere is followed
    /// [env: GOODBODY_COORDINATOR_FILE, used only when no flag names another source].
    #[arg(long, conflicts_with = "coordinator")]
    pub coordinator_file: Option<PathBuf>,
    /// File holding the shared token (else GOODBODY_TOKEN_FILE, else GOODBODY_TOKEN).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// PEM CA certificate to trust when the coordinator uses TLS.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
}

impl ConnArgs {
    /// The coordinator's URL: `--coordinator`, else `GOODBODY_COORDINATOR` when no
    /// `--coordinator-file` is given.
    pub fn url(&self) -> Option<String> {
        if self.coordinator.is_none() && self.coordinator_file.is_some() {
            return None;
        }
        self.coordinator.clone().or_else(|| {
            std::env::var("GOODBODY_COORDINATOR")
                .ok()
                .filter(|u| !u.is_empty())
        })
    }

    /// The file to follow for the coordinator's URL: `--coordinator-file`, else
    /// `GOODBODY_COORDINATOR_FILE` when no URL is named by flag or environment.
    pub fn url_file(&self) -> Option<PathBuf> {
        if self.coordinator_file.is_some() {
            return self.coordinator_file.clone();
        }
        if self.url().is_some() {
            return None;
        }
        std::env::var_os("GOODBODY_COORDINATOR_FILE")
            .filter(|f| !f.is_empty())
            .map(PathBuf::from)
    }

    /// A channel to the named coordinator: followed through its file, else at its URL;
    /// `None` when neither is named.
    pub fn channel(&self) -> anyhow::Result<Option<Channel>> {
        let ca = self.tls_ca_pem()?;
        if let Some(f) = self.url_file() {
            return Ok(Some(channel::followed(&f, ca.as_deref())?));
        }
        self.url()
            .map(|u| channel::channel(&u, ca.as_deref()))
            .transpose()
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

#[cfg(test)]
mod tests {
    use super::*;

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
