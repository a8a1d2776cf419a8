//! Work off the interpreter's lock that still hears Ctrl-C.
//!
//! Python runs its signal handlers only on the main thread and only between bytecodes:
//! a call that held the thread inside Rust until its work was done would hear Ctrl-C
//! only afterwards. So the work runs on a thread of its own, and the calling thread
//! waits for it in short slices without the GIL, asking Python between slices whether a
//! signal came (`check_signals`, which raises `KeyboardInterrupt` for SIGINT). On an
//! interrupt the caller gets the exception at once; the work is told through `cancel`
//! where it can stop early (a campaign run), and is otherwise left to finish on its own
//! thread, its result dropped.

use std::sync::{mpsc, Mutex};
use std::time::Duration;

use pyo3::prelude::*;

/// How often a waiting call asks Python for signals.
const SLICE: Duration = Duration::from_millis(50);

/// Runs `work` on its own thread (inside a rayon pool of `threads` threads when given)
/// and returns its result, or raises `KeyboardInterrupt` as soon as Ctrl-C comes.
pub fn off_the_lock<T: Send + 'static>(
    py: Python<'_>,
    threads: Option<usize>,
    work: impl FnOnce() -> anyhow::Result<T> + Send + 'static,
) -> PyResult<T> {
    let pool = match threads {
        Some(0) => return Err(crate::Error::new_err("threads must be at least 1")),
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| crate::Error::new_err(format!("a pool of {n} threads: {e}")))?,
        ),
        None => None,
    };
    let (tx, rx) = mpsc::channel();
    let rx = Mutex::new(rx);
    std::thread::Builder::new()
        .name("goodbody-call".into())
        .spawn(move || {
            let r = match &pool {
                Some(p) => p.install(work),
                None => work(),
            };
            let _ = tx.send(r);
        })
        .map_err(|e| crate::Error::new_err(format!("starting the call's thread: {e}")))?;
    wait_for(py, &rx, None, || {})?
        .ok_or_else(|| crate::Error::new_err("the call ended without a result"))?
        .map_err(|e| crate::error(&e))
}

/// Waits for what `rx` brings (a receiver in a mutex, which the lock-free slices can
/// share with no interpreter), up to `timeout` (for ever with `None`), hearing Ctrl-C:
/// `Ok(None)` when the time ran out; `KeyboardInterrupt` (after `cancel`) on Ctrl-C; an
/// error when the sender is gone without sending (its thread panicked).
pub fn wait_for<T: Send>(
    py: Python<'_>,
    rx: &Mutex<mpsc::Receiver<T>>,
    timeout: Option<Duration>,
    cancel: impl FnOnce(),
) -> PyResult<Option<T>> {
    let start = std::time::Instant::now();
    loop {
        let slice = match timeout {
            Some(t) => match t.checked_sub(start.elapsed()) {
                Some(left) if !left.is_zero() => left.min(SLICE),
                _ => return Ok(None),
            },
            None => SLICE,
        };
        let got = py.detach(|| match rx.lock() {
            Ok(rx) => rx.recv_timeout(slice),
            Err(_) => Err(mpsc::RecvTimeoutError::Disconnected),
        });
        match got {
            Ok(v) => return Ok(Some(v)),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if let Err(e) = py.check_signals() {
                    cancel();
                    return Err(e);
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => return Err(crate::Error::new_err(
                "goodbody's work thread stopped without an answer (a panic: see standard error)",
            )),
        }
    }
}
