//! coordctl's commands called from Python: the arguments go through coordctl's own
//! parser, so a Python keyword means exactly what its flag means and a bad value is
//! refused with the command line's message.

use clap::Parser;
use goodbody_coordctl::commands::{self, Cli, Command};
use goodbody_coordctl::output::{Output, OutputMode};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::wait::off_the_lock;

/// Parses `argv` (without the program's name) as coordctl's command line; a refusal
/// carries clap's message without its "For more information" hint.
pub fn parse(argv: &[String]) -> PyResult<Cli> {
    let args = std::iter::once("coordctl".to_string()).chain(argv.iter().cloned());
    Cli::try_parse_from(args).map_err(|e| {
        let text = e.render().to_string();
        let text = text
            .split("\n\nFor more information")
            .next()
            .unwrap_or(&text);
        crate::Error::new_err(text.trim().trim_start_matches("error: ").to_string())
    })
}

/// Runs the coordctl command `argv` (e.g. `["design", "--l1", "0.5,0.5", ...]`) with
/// `--json` and returns what it prints: the JSON text its `--json` mode writes.
/// `threads` sizes the pool the command's parallel work runs on (default: rayon's global
/// pool, one thread per core).
#[pyfunction]
#[pyo3(signature = (argv, threads = None))]
pub fn command(py: Python<'_>, argv: Vec<String>, threads: Option<usize>) -> PyResult<String> {
    let cli = parse(&argv)?;
    if matches!(cli.command, Command::Run(_)) {
        return Err(crate::Error::new_err(
            "a campaign run is goodbody.run (it can be interrupted and shows progress)",
        ));
    }
    off_the_lock(py, threads, move || {
        let mut buf = Vec::new();
        let mut out = Output::new(OutputMode::Json, &mut buf);
        commands::run(cli.command, &mut out)?;
        Ok(String::from_utf8(buf)?)
    })
}

/// `coordctl simulate` (`argv` without the subcommand): its JSON report, and per
/// environment the six columns of its trace (`t`, `x`, `y`, `a`, `s1`, `s2`) as
/// little-endian float64 bytes, for NumPy to take without copying element by element.
#[pyfunction]
pub fn simulate<'py>(
    py: Python<'py>,
    argv: Vec<String>,
) -> PyResult<(String, Vec<Vec<Bound<'py, PyBytes>>>)> {
    let mut full = vec!["simulate".to_string()];
    full.extend(argv);
    let Command::Simulate(args) = parse(&full)?.command else {
        return Err(crate::Error::new_err("not a simulate command line"));
    };
    let (report, traces) = off_the_lock(py, None, move || commands::simulate::simulate(&args))?;
    let json = serde_json::to_string(&report).map_err(|e| crate::error(&e.into()))?;
    let bytes = |v: &[f64]| {
        let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        PyBytes::new(py, &raw)
    };
    let columns = traces
        .iter()
        .map(|t| {
            [&t.t, &t.x, &t.y, &t.a, &t.s1, &t.s2]
                .map(|c| bytes(c))
                .to_vec()
        })
        .collect();
    Ok((json, columns))
}
