//! The one stop signal of every binary.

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
