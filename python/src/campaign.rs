//! A campaign seen from Python: a database file read-only, or a running coordinator over
//! gRPC, through coordctl's [`Source`] — the same records `coordctl status` and
//! `coordctl export` read. Tables cross into Python as Parquet bytes written by
//! coordctl's own exporter, which pyarrow reads into columns: no Python object per row,
//! and the values are the export's by construction.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use clap::ValueEnum;
use goodbody_coordctl::source::Source;
use goodbody_coordinator::records::GroupBy;
use goodbody_report::tables::{self, What};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::wait::off_the_lock;

/// An open campaign.
#[pyclass(module = "goodbody._native")]
pub struct Campaign {
    runtime: Arc<tokio::runtime::Runtime>,
    source: Arc<Mutex<Option<Source>>>,
    name: String,
}

/// A value of a clap enum named as on the command line (`training`, `method`).
fn named<T: ValueEnum>(what: &str, value: &str) -> PyResult<T> {
    T::from_str(value, false).map_err(|_| {
        let names: Vec<String> = T::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value().map(|p| p.get_name().to_string()))
            .collect();
        crate::Error::new_err(format!(
            "{what} '{value}' is not one of: {}",
            names.join(", ")
        ))
    })
}

impl Campaign {
    /// Runs `f` on the source, on the campaign's runtime, off the interpreter's lock.
    fn with_source<T: Send + 'static>(
        &self,
        py: Python<'_>,
        f: impl for<'s> FnOnce(&'s mut Source) -> futures_like::Boxed<'s, T> + Send + 'static,
    ) -> PyResult<T> {
        let (runtime, source) = (self.runtime.clone(), self.source.clone());
        off_the_lock(py, None, move || {
            let mut guard = source.lock().map_err(|_| {
                anyhow::anyhow!("the campaign's connection was poisoned by a panic")
            })?;
            let src = guard
                .as_mut()
                .ok_or_else(|| anyhow::anyhow!("the campaign is closed"))?;
            runtime.block_on(f(src))
        })
    }
}

/// A boxed future borrowing the source, the shape `with_source` takes.
mod futures_like {
    pub type Boxed<'s, T> =
        std::pin::Pin<Box<dyn std::future::Future<Output = anyhow::Result<T>> + Send + 's>>;
}

#[pymethods]
impl Campaign {
    /// Opens a campaign database read-only (never created, migrated or written), as
    /// `coordctl status --db PATH` does.
    #[staticmethod]
    fn open_database(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let runtime =
            Arc::new(goodbody_coordctl::commands::runtime().map_err(|e| crate::error(&e))?);
        let rt = runtime.clone();
        let name = path.display().to_string();
        let source = off_the_lock(py, None, move || rt.block_on(Source::read_only(&path)))?;
        Ok(Self {
            runtime,
            source: Arc::new(Mutex::new(Some(source))),
            name,
        })
    }

    /// Connects to a running coordinator at `url`, with a bearer token (given, read from
    /// `token_file` as `--token-file` reads it, or from the environment as coordctl
    /// does) and a CA certificate file to trust over TLS.
    #[staticmethod]
    #[pyo3(signature = (url, token = None, token_file = None, tls_ca = None))]
    fn connect(
        url: String,
        token: Option<String>,
        token_file: Option<PathBuf>,
        tls_ca: Option<PathBuf>,
    ) -> PyResult<Self> {
        if token.is_some() && token_file.is_some() {
            return Err(crate::Error::new_err("give token or token_file, not both"));
        }
        // The flags coordctl reads a token file and a CA file from, read as it reads them.
        let conn = goodbody_process::flags::ConnArgs {
            coordinator: Some(url.clone()),
            coordinator_file: None,
            token_file,
            tls_ca,
        };
        let token = match token {
            Some(t) => Some(t),
            None => conn.token().map_err(|e| crate::error(&e))?,
        };
        let ca = conn.tls_ca_pem().map_err(|e| crate::error(&e))?;
        let runtime =
            Arc::new(goodbody_coordctl::commands::runtime().map_err(|e| crate::error(&e))?);
        // The channel connects lazily, on the runtime that will drive it.
        let source = {
            let _guard = runtime.enter();
            Source::connect_to(&url, token.as_deref(), ca.as_deref())
                .map_err(|e| crate::error(&e))?
        };
        Ok(Self {
            runtime,
            source: Arc::new(Mutex::new(Some(source))),
            name: url,
        })
    }

    /// Where the campaign is read from: the database's path or the coordinator's URL.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// `coordctl status --json`, grouped `by` phase, method, design or reason.
    #[pyo3(signature = (by = "phase".to_string()))]
    fn status(&self, py: Python<'_>, by: String) -> PyResult<String> {
        let by: GroupBy = named("by", &by)?;
        self.with_source(py, move |s| {
            Box::pin(async move { Ok(serde_json::to_string(&s.status(by).await?)?) })
        })
    }

    /// The table `what` (`training`, `sweep`, ..., as `coordctl export --what`) as the
    /// bytes of the Parquet file `coordctl export --format parquet` writes (uncompressed:
    /// the same columns and values), and its rows.
    #[pyo3(signature = (what, provenance = true))]
    fn table<'py>(
        &self,
        py: Python<'py>,
        what: String,
        provenance: bool,
    ) -> PyResult<(Bound<'py, PyBytes>, usize)> {
        let what: What = named("table", &what)?;
        let (bytes, rows) = self.with_source(py, move |s| {
            Box::pin(async move {
                let records = s.export(what.phase()).await?;
                let table = tables::table(what, &records, provenance)?;
                Ok((
                    tables::parquet::to_parquet_uncompressed(&table)?,
                    table.rows.len(),
                ))
            })
        })?;
        Ok((PyBytes::new(py, &bytes), rows))
    }

    /// The rows of table `what` among the next results stored after `cursor` (at most
    /// `limit` results read, one bounded read of the storing order as the dashboard
    /// makes), waiting up to `wait_ms` for the next when none is there yet (a long poll
    /// of the coordinator; a database file is read again every 100 ms): the Parquet
    /// bytes (`None` when none of them belong to the table), their rows, the cursor
    /// after them, and whether the read was full (more are waiting).
    #[pyo3(signature = (what, cursor, limit = 5000, provenance = true, wait_ms = 0))]
    #[allow(clippy::type_complexity)]
    fn since<'py>(
        &self,
        py: Python<'py>,
        what: String,
        cursor: u64,
        limit: u32,
        provenance: bool,
        wait_ms: u32,
    ) -> PyResult<(Option<Bound<'py, PyBytes>>, usize, u64, bool)> {
        let what: What = named("table", &what)?;
        let limit = limit.clamp(1, goodbody_coordinator::store::views::MAX_RESULTS);
        let (bytes, rows, next, full) = self.with_source(py, move |s| {
            Box::pin(async move {
                let wait = std::time::Duration::from_millis(u64::from(wait_ms));
                let numbered = s.results_since(cursor, limit, wait).await?;
                let next = numbered.last().map_or(cursor, |(order, _)| *order);
                let full = numbered.len() as u32 == limit;
                let records: Vec<_> = numbered.into_iter().map(|(_, r)| r).collect();
                let table = tables::table(what, &records, provenance)?;
                let bytes = if table.rows.is_empty() {
                    None
                } else {
                    Some(tables::parquet::to_parquet_uncompressed(&table)?)
                };
                Ok((bytes, table.rows.len(), next, full))
            })
        })?;
        Ok((bytes.map(|b| PyBytes::new(py, &b)), rows, next, full))
    }

    /// Closes the database or the connection (reads after it are refused).
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        let (runtime, source) = (self.runtime.clone(), self.source.clone());
        off_the_lock(py, None, move || {
            let taken = source.lock().ok().and_then(|mut g| g.take());
            if let Some(Source::Local(store)) = taken {
                runtime.block_on(store.close());
            }
            Ok(())
        })
    }
}
