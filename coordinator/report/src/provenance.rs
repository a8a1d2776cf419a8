//! Where a report's numbers came from: per source read (a database, a coordinator, a
//! Parquet table), the campaigns submitted to it with the SHA-256 of each campaign file,
//! the builds, instruction sets and CPUs its results name with their job counts, and
//! when its results were stored; and the program that wrote the report.
//!
//! Everything but [`Written`] follows from the sources alone, so `coordctl verify`
//! rebuilds it from the same files and compares it with the rest of the report; the
//! writer's build and the date are what a rebuild cannot repeat.

use std::collections::BTreeMap;

use goodbody_coordinator::digest::sha256_hex;
use goodbody_coordinator::records::ResultRecord;

use crate::Stored;
use goodbody_worker::build_info::{BuildInfo, BUILD};
use serde::Serialize;

/// A report's provenance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportProvenance {
    /// The program that wrote the report, and when.
    pub written: Written,
    /// The engine of every job's kernel (workers run no other).
    pub engine: String,
    /// Each source read, in the order given.
    pub sources: Vec<SourceProvenance>,
}

/// The program that wrote a report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Written {
    /// Its build.
    pub build: BuildInfo,
    /// When (UTC, RFC 3339).
    pub date: String,
}

/// How many of a source's results name one value.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Count {
    /// The value ("" when the results predate the field).
    pub name: String,
    /// Results naming it.
    pub jobs: u64,
}

/// A campaign a source holds results of.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CampaignProvenance {
    /// Its name.
    pub name: String,
    /// Its seed (not in a table).
    pub seed: Option<u64>,
    /// SHA-256 of the campaign file as submitted (not in a table).
    pub file_sha256: Option<String>,
    /// When it was submitted (not in a table).
    pub submitted: Option<String>,
}

/// One source of a report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SourceProvenance {
    /// Its file name (`coordinator` for a running one).
    pub source: String,
    /// `database`, `table` or `coordinator`.
    pub kind: String,
    /// The campaigns it holds results of.
    pub campaigns: Vec<CampaignProvenance>,
    /// Its results.
    pub jobs: u64,
    /// Their CPU seconds.
    pub cpu_seconds: f64,
    /// When its first result was stored (unknown for a table exported before its rows
    /// carried the time).
    pub first_result: Option<String>,
    /// When its last result was stored (unknown likewise).
    pub last_result: Option<String>,
    /// Seconds from the first result stored to the last.
    pub wall_seconds: Option<f64>,
    /// The builds that computed its results.
    pub builds: Vec<Count>,
    /// The kernel builds (instruction sets) they ran.
    pub isa: Vec<Count>,
    /// The CPU models they ran on.
    pub cpus: Vec<Count>,
    /// Distinct hosts.
    pub hosts: u64,
    /// Results taken from other databases by their content keys, per database (empty
    /// when every result was computed for this one).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub reused: Vec<ReusedFrom>,
}

/// Results a source took from another database instead of computing them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReusedFrom {
    /// The database they were taken from.
    pub origin: String,
    /// How many.
    pub jobs: u64,
    /// The CPU seconds they cost when computed.
    pub cpu_seconds: f64,
}

fn counts<'a>(values: impl Iterator<Item = &'a str>) -> Vec<Count> {
    let mut by: BTreeMap<&str, u64> = BTreeMap::new();
    for v in values {
        *by.entry(v).or_default() += 1;
    }
    by.into_iter()
        .map(|(name, jobs)| Count {
            name: name.to_string(),
            jobs,
        })
        .collect()
}

/// The provenance of one source: its results, and what its database says of them
/// (`None` for a table, which holds results only).
pub fn source(
    name: &str,
    kind: &str,
    records: &[ResultRecord],
    stored: Option<&Stored>,
) -> SourceProvenance {
    let campaigns = match stored {
        Some(s) => s
            .campaigns
            .iter()
            .map(|c| CampaignProvenance {
                name: c.name.clone(),
                seed: Some(c.seed),
                file_sha256: Some(sha256_hex(c.source.as_bytes())),
                submitted: Some(utc(c.created_ms)),
            })
            .collect(),
        None => {
            let mut names: Vec<&str> = records
                .iter()
                .map(|r| r.job_key.split_once(':').map_or("", |(c, _)| c))
                .collect();
            names.sort_unstable();
            names.dedup();
            names
                .into_iter()
                .map(|n| CampaignProvenance {
                    name: n.to_string(),
                    seed: None,
                    file_sha256: None,
                    submitted: None,
                })
                .collect()
        }
    };
    // A database's own index gives the span; a table's rows carry their storing times
    // (0 in tables exported before they did).
    let span = stored.and_then(|s| s.span).or_else(|| {
        let times = records.iter().map(|r| r.stored_ms).filter(|&t| t > 0);
        times.clone().min().zip(times.max())
    });
    let mut hosts: Vec<&str> = records.iter().map(|r| r.provenance.host.as_str()).collect();
    hosts.sort_unstable();
    hosts.dedup();
    SourceProvenance {
        source: name.to_string(),
        kind: kind.to_string(),
        campaigns,
        jobs: records.len() as u64,
        cpu_seconds: records.iter().map(|r| r.provenance.cpu_seconds).sum(),
        first_result: span.map(|(a, _)| utc(a)),
        last_result: span.map(|(_, b)| utc(b)),
        wall_seconds: span.map(|(a, b)| (b - a) as f64 / 1000.0),
        builds: counts(records.iter().map(|r| r.provenance.build.as_str())),
        isa: counts(records.iter().map(|r| r.provenance.isa.as_str())),
        cpus: counts(records.iter().map(|r| r.provenance.cpu.as_str())),
        hosts: hosts.len() as u64,
        reused: reused(records),
    }
}

fn reused(records: &[ResultRecord]) -> Vec<ReusedFrom> {
    let mut by: BTreeMap<&str, (u64, f64)> = BTreeMap::new();
    for r in records.iter().filter(|r| !r.origin.is_empty()) {
        let e = by.entry(r.origin.as_str()).or_default();
        e.0 += 1;
        e.1 += r.provenance.cpu_seconds;
    }
    by.into_iter()
        .map(|(origin, (jobs, cpu_seconds))| ReusedFrom {
            origin: origin.to_string(),
            jobs,
            cpu_seconds,
        })
        .collect()
}

/// The provenance of a report of `sources`, written now by this program.
pub fn report(sources: Vec<SourceProvenance>) -> ReportProvenance {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64);
    ReportProvenance {
        written: Written {
            build: BUILD,
            date: utc(now),
        },
        engine: goodbody_common::job::scoring::Scoring::default()
            .engine
            .name()
            .to_string(),
        sources,
    }
}

/// `ms` since the epoch as UTC, RFC 3339 to the second (`1970-01-01T00:00:00Z`).
pub fn utc(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let (days, rest) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Days to a civil date (Howard Hinnant's algorithm, proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rest / 3600,
        rest % 3600 / 60,
        rest % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_utc_rfc_3339() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        // 2000-02-29 (a leap day of a century leap year) 12:34:56.789.
        assert_eq!(utc(951_827_696_789), "2000-02-29T12:34:56Z");
        assert_eq!(utc(1_798_675_200_000), "2026-12-31T00:00:00Z");
        assert_eq!(utc(-1000), "1969-12-31T23:59:59Z");
    }
}
