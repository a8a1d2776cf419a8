//! The dashboard's share of the load: its overview and `/api/status` fetched over plain
//! HTTP/1.1 at a fixed rate for the whole run, each fetch timed from request to last byte.

use std::time::{Duration, Instant};

use tokio::sync::watch;

/// Fetches `path` from `addr` over HTTP/1.1 and checks it is answered 200.
async fn fetch(addr: std::net::SocketAddr, path: &str) -> anyhow::Result<()> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await?;
    s.write_all(
        format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .await?;
    let mut answer = Vec::new();
    s.read_to_end(&mut answer).await?;
    anyhow::ensure!(
        answer.starts_with(b"HTTP/1.1 200"),
        "dashboard {path}: {}",
        String::from_utf8_lossy(&answer[..answer.len().min(80)])
    );
    Ok(())
}

/// Fetches the overview and `/api/status`, `hz` times a second each, until `stop`; the
/// time each fetch took, in ms.
pub async fn poll_dashboard(
    addr: std::net::SocketAddr,
    hz: f64,
    mut stop: watch::Receiver<bool>,
) -> anyhow::Result<Vec<f64>> {
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut took = Vec::new();
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return Ok(took),
        }
        for path in ["/", "/api/status"] {
            let t = Instant::now();
            fetch(addr, path).await?;
            took.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
}
