//! `goodbody._native`, the extension module under the `goodbody` Python package: the
//! same code as `coordctl`, called in-process.
//!
//! Everything the package computes goes through coordctl's own argument parser and
//! command handlers (`command`), so a Python call and the command line it stands for
//! give the same bits and refuse bad input with the same message; only what the command
//! line writes to files instead of returning (a simulation's trajectories, a table's
//! rows) has its own entry here, built from the same functions. Long calls run off the
//! interpreter's lock on a thread of their own while the caller's thread watches for
//! Ctrl-C (`wait`), so they release the GIL and stop on `KeyboardInterrupt`.

use pyo3::prelude::*;

mod campaign;
mod command;
mod run;
mod wait;

pyo3::create_exception!(
    _native,
    Error,
    pyo3::exceptions::PyException,
    "A refusal or failure of goodbody, with the message coordctl prints for it."
);

/// An error of a command as a Python exception carrying coordctl's message (what it
/// prints after `coordctl: error: `).
pub(crate) fn error(e: &anyhow::Error) -> PyErr {
    Error::new_err(format!("{e:#}"))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("BUILD", goodbody_worker::build_info::BUILD.id())?;
    m.add_function(wrap_pyfunction!(command::command, m)?)?;
    m.add_function(wrap_pyfunction!(command::simulate, m)?)?;
    m.add_class::<campaign::Campaign>()?;
    m.add_class::<run::Run>()?;
    Ok(())
}
