//! The one stop signal of every binary.

use std::future::Future;

/// Resolves at the first SIGTERM or SIGINT (the one stop signal of every binary: SLURM
/// preemption, `scancel`, Ctrl-C). Logs which arrived. The handlers are installed when
/// this is called, not when the future is first polled, so a signal that arrives in
/// between (a coordinator stopped just after it printed its address) stops the process
/// cleanly instead of killing it. Call it inside the Tokio runtime.
pub fn stop_signal() -> impl Future<Output = ()> {
    use tokio::signal::unix::{signal, SignalKind};
    let handlers = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    );
    async move {
        match handlers {
            (Ok(mut term), Ok(mut int)) => tokio::select! {
                _ = term.recv() => tracing::info!("SIGTERM"),
                _ = int.recv() => tracing::info!("SIGINT"),
            },
            // Without signal handlers the process cannot be stopped gracefully; run until
            // killed.
            _ => std::future::pending().await,
        }
    }
}
