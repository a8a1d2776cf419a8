//! A campaign run from Python: `coordctl run` on a thread of its own, which the caller
//! polls (for a progress bar) and can interrupt as Ctrl-C interrupts the command — its
//! workers stop, their jobs return to pending, and running it again resumes.

use std::path::PathBuf;
use std::sync::{mpsc, Mutex};
use std::time::Duration;

use goodbody_coordctl::commands::run::{self, run_until};
use goodbody_coordctl::commands::Command;
use goodbody_coordctl::output::{Output, OutputMode};
use pyo3::prelude::*;
use tokio::sync::watch;

use crate::wait::wait_for;

/// A campaign running in the background.
#[pyclass(module = "goodbody._native")]
pub struct Run {
    interrupt: watch::Sender<bool>,
    done: Mutex<mpsc::Receiver<anyhow::Result<String>>>,
    outcome: Option<Result<String, String>>,
    db: PathBuf,
    out: PathBuf,
}

#[pymethods]
impl Run {
    /// Starts `coordctl run ARGV...` (`argv` without the subcommand); the campaign file
    /// is read and checked first, so a bad one is refused here.
    #[staticmethod]
    fn start(argv: Vec<String>) -> PyResult<Self> {
        let mut full = vec!["--json".to_string(), "run".to_string()];
        full.extend(argv);
        let Command::Run(args) = crate::command::parse(&full)?.command else {
            return Err(crate::Error::new_err("not a run command line"));
        };
        let (_, campaign) = run::read_campaign(&args).map_err(|e| crate::error(&e))?;
        let (out, db) = run::places(&args, &campaign.name);
        let (interrupt, mut heard) = watch::channel(false);
        let (tx, done) = mpsc::channel();
        std::thread::Builder::new()
            .name("goodbody-run".into())
            .spawn(move || {
                let r = (|| {
                    let runtime = goodbody_coordctl::commands::runtime()?;
                    let mut buf = Vec::new();
                    let mut output = Output::new(OutputMode::Json, &mut buf);
                    runtime.block_on(run_until(&args, &mut output, async move {
                        let _ = heard.wait_for(|s| *s).await;
                    }))?;
                    Ok(String::from_utf8(buf)?)
                })();
                let _ = tx.send(r);
            })
            .map_err(|e| crate::Error::new_err(format!("starting the run's thread: {e}")))?;
        Ok(Self {
            interrupt,
            done: Mutex::new(done),
            outcome: None,
            db,
            out,
        })
    }

    /// The run's database.
    #[getter]
    fn db(&self) -> PathBuf {
        self.db.clone()
    }

    /// The run's output folder (its report is written there).
    #[getter]
    fn out(&self) -> PathBuf {
        self.out.clone()
    }

    /// Asks the run to stop as Ctrl-C does (it goes on until its workers have handed
    /// their jobs back; `wait` for it).
    fn interrupt(&self) {
        let _ = self.interrupt.send(true);
    }

    /// Waits up to `timeout` seconds (for ever with `None`) for the run to end: the JSON
    /// `coordctl run --json` prints, or `None` while it runs. Ctrl-C while waiting
    /// interrupts the run and raises `KeyboardInterrupt`.
    #[pyo3(signature = (timeout = None))]
    fn wait(&mut self, py: Python<'_>, timeout: Option<f64>) -> PyResult<Option<String>> {
        if self.outcome.is_none() {
            let timeout = match timeout {
                Some(t) if t.is_finite() && t >= 0.0 => Some(Duration::from_secs_f64(t)),
                Some(t) => {
                    return Err(crate::Error::new_err(format!(
                        "timeout {t} is not a number of seconds"
                    )))
                }
                None => None,
            };
            let interrupt = self.interrupt.clone();
            match wait_for(py, &self.done, timeout, move || {
                let _ = interrupt.send(true);
            })? {
                None => return Ok(None),
                Some(r) => self.outcome = Some(r.map_err(|e| format!("{e:#}"))),
            }
        }
        match self.outcome.as_ref() {
            Some(Ok(json)) => Ok(Some(json.clone())),
            Some(Err(e)) => Err(crate::Error::new_err(e.clone())),
            None => Ok(None),
        }
    }
}
