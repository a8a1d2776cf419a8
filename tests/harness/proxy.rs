//! A small fault-injecting TCP proxy for the fault tests: it forwards to one upstream
//! address and, switched at any moment, adds a delay to every chunk, swallows everything
//! (connections accepted and never answered: a black hole), swallows the answers only
//! (requests arrive, answers are lost: a one-way link), or resets every connection
//! (RST, mid-stream). Threads, plain sockets; it stops when dropped.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What the proxy does to traffic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Forward as it comes.
    Pass,
    /// Forward each chunk after this delay (in each direction).
    Delay(Duration),
    /// Accept, read and drop everything; answer nothing.
    BlackHole,
    /// Forward what clients send, swallow what the upstream answers; a connection that
    /// lost an answer is reset once the mode ends (its stream has a hole).
    AnswersLost,
    /// Reset every connection, new and old.
    Reset,
}

/// A TCP proxy between a worker and its coordinator that injects the faults of its `Mode`.
pub struct Proxy {
    /// Where clients connect.
    pub addr: SocketAddr,
    mode: Arc<Mutex<Mode>>,
    stop: Arc<AtomicBool>,
}

/// Connections reset and bytes swallowed, over every proxy of the process.
static RESETS: AtomicU64 = AtomicU64::new(0);
static SWALLOWED: AtomicU64 = AtomicU64::new(0);

/// Closes a socket with RST instead of FIN (linger 0).
fn reset(s: &TcpStream) {
    let l = libc::linger {
        l_onoff: 1,
        l_linger: 0,
    };
    // SAFETY: setsockopt on a socket we own, with a correctly sized linger value.
    unsafe {
        libc::setsockopt(
            s.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_LINGER,
            &l as *const _ as *const libc::c_void,
            std::mem::size_of::<libc::linger>() as u32,
        );
    }
    let _ = s.shutdown(std::net::Shutdown::Both);
    RESETS.fetch_add(1, Ordering::Relaxed);
}

/// Copies `from` to `to` under the mode; `answers` says the direction is upstream to client.
fn pump(
    mut from: TcpStream,
    mut to: TcpStream,
    answers: bool,
    mode: Arc<Mutex<Mode>>,
    stop: Arc<AtomicBool>,
) {
    let _ = from.set_read_timeout(Some(Duration::from_millis(50)));
    let mut buf = vec![0u8; 64 << 10];
    let mut holed = false;
    while !stop.load(Ordering::Relaxed) {
        let m = *mode.lock().unwrap();
        if m == Mode::Reset || (holed && m != Mode::AnswersLost) {
            reset(&from);
            reset(&to);
            return;
        }
        let n = match from.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(_) => break,
        };
        match *mode.lock().unwrap() {
            Mode::BlackHole => {
                SWALLOWED.fetch_add(n as u64, Ordering::Relaxed);
                continue;
            }
            Mode::AnswersLost if answers => {
                SWALLOWED.fetch_add(n as u64, Ordering::Relaxed);
                holed = true;
                continue;
            }
            Mode::Delay(d) => std::thread::sleep(d),
            Mode::Reset => {
                reset(&from);
                reset(&to);
                return;
            }
            Mode::Pass | Mode::AnswersLost => {}
        }
        if to.write_all(&buf[..n]).is_err() {
            break;
        }
    }
    let _ = to.shutdown(std::net::Shutdown::Write);
}

impl Proxy {
    /// Starts forwarding to `upstream`.
    pub fn start(upstream: SocketAddr) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let addr = listener.local_addr().unwrap();
        let mode = Arc::new(Mutex::new(Mode::Pass));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, st) = (mode.clone(), stop.clone());
        std::thread::spawn(move || {
            while !st.load(Ordering::Relaxed) {
                let client = match listener.accept() {
                    Ok((c, _)) => c,
                    Err(_) => {
                        std::thread::sleep(Duration::from_millis(10));
                        continue;
                    }
                };
                let _ = client.set_nonblocking(false);
                match *m.lock().unwrap() {
                    Mode::Reset => {
                        reset(&client);
                        continue;
                    }
                    Mode::BlackHole => {
                        // Held open and read from, never answered.
                        let (m2, st2) = (m.clone(), st.clone());
                        std::thread::spawn(move || {
                            let sink = TcpStream::connect(upstream).ok();
                            if let Some(up) = sink {
                                pump(client, up, false, m2, st2);
                            }
                        });
                        continue;
                    }
                    _ => {}
                }
                let Ok(up) = TcpStream::connect(upstream) else {
                    reset(&client);
                    continue;
                };
                let _ = up.set_nodelay(true);
                let _ = client.set_nodelay(true);
                let (c2, u2) = (client.try_clone().unwrap(), up.try_clone().unwrap());
                let (m1, s1, m2, s2) = (m.clone(), st.clone(), m.clone(), st.clone());
                std::thread::spawn(move || pump(client, up, false, m1, s1));
                std::thread::spawn(move || pump(u2, c2, true, m2, s2));
            }
        });
        Proxy { addr, mode, stop }
    }

    /// Sockets reset so far (by every proxy of this process).
    pub fn resets() -> u64 {
        RESETS.load(Ordering::Relaxed)
    }

    /// Bytes swallowed by black holes and lost answers so far (by every proxy of this process).
    pub fn swallowed() -> u64 {
        SWALLOWED.load(Ordering::Relaxed)
    }

    /// Switches what it does, for new and open connections alike.
    pub fn set(&self, mode: Mode) {
        *self.mode.lock().unwrap() = mode;
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}
