//! systemd notification (READY, STATUS, STOPPING) and the watchdog, over `$NOTIFY_SOCKET`.
//!
//! A plain datagram socket rather than the sd-notify crate: the socket path can be given
//! explicitly, so tests bind their own socket instead of changing the process environment.
//!
//! The watchdog pings only while the control loop is healthy: a thread wakes every half
//! WATCHDOG_USEC and sends WATCHDOG=1 only if the loop marked a healthy tick recently. A loop
//! that stalls or keeps overrunning therefore stops the pings, and systemd kills and restarts
//! the service, instead of a separate thread keeping a dead loop looking alive.

use super::clock;
use super::health::LoopHealth;
use super::logging::RateLimited;
use std::io;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// A notification could not be sent.
#[derive(Debug, thiserror::Error)]
#[error("systemd notification to {socket} failed: {error}")]
pub struct NotifyError {
    socket: String,
    error: io::Error,
}

/// A connection to the service manager's notification socket.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    addr: SocketAddr,
    name: String,
}

impl Notifier {
    /// The socket named by `$NOTIFY_SOCKET`; `None` when not run by systemd (Type=notify).
    pub fn from_env() -> Result<Option<Self>, NotifyError> {
        match std::env::var("NOTIFY_SOCKET") {
            Ok(path) if !path.is_empty() => Self::connect(&path).map(Some),
            _ => Ok(None),
        }
    }

    /// The socket at `path`; a leading `@` names an abstract socket, as in `$NOTIFY_SOCKET`.
    pub fn connect(path: &str) -> Result<Self, NotifyError> {
        let err = |error| NotifyError {
            socket: path.to_owned(),
            error,
        };
        let addr = match path.strip_prefix('@') {
            Some(name) => SocketAddr::from_abstract_name(name.as_bytes()),
            None => SocketAddr::from_pathname(path),
        }
        .map_err(err)?;
        let socket = UnixDatagram::unbound().map_err(err)?;
        // systemd reads the socket promptly; never let a stuck manager stall the caller.
        socket
            .set_write_timeout(Some(Duration::from_secs(1)))
            .map_err(err)?;
        Ok(Self {
            socket,
            addr,
            name: path.to_owned(),
        })
    }

    /// Sends raw `KEY=VALUE` lines.
    pub fn send(&self, state: &str) -> Result<(), NotifyError> {
        self.socket
            .send_to_addr(state.as_bytes(), &self.addr)
            .map(drop)
            .map_err(|error| NotifyError {
                socket: self.name.clone(),
                error,
            })
    }

    /// READY=1: start-up is complete (bus open, DBC loaded, design validated).
    pub fn ready(&self) -> Result<(), NotifyError> {
        self.send("READY=1")
    }

    /// STATUS=...: one line shown by `systemctl status`.
    pub fn status(&self, status: &str) -> Result<(), NotifyError> {
        self.send(&format!("STATUS={}", status.replace('\n', " ")))
    }

    /// WATCHDOG=1: the service is alive.
    pub fn watchdog(&self) -> Result<(), NotifyError> {
        self.send("WATCHDOG=1")
    }

    /// STOPPING=1: shutting down (the safe command is being sent).
    pub fn stopping(&self) -> Result<(), NotifyError> {
        self.send("STOPPING=1")
    }
}

/// The watchdog timeout the service manager asks for, ns: WATCHDOG_USEC, if WATCHDOG_PID is
/// unset or ours (a forked child must not ping for its parent).
pub fn watchdog_timeout_ns(usec: Option<&str>, pid: Option<&str>, my_pid: u32) -> Option<u64> {
    if let Some(pid) = pid {
        if pid.trim().parse::<u32>().ok() != Some(my_pid) {
            return None;
        }
    }
    let usec: u64 = usec?.trim().parse().ok()?;
    (usec > 0).then(|| usec.saturating_mul(1000))
}

/// What one watchdog poll did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ping {
    /// WATCHDOG=1 was sent.
    Sent,
    /// Not sent: the loop's last healthy tick is older than allowed, or there was none.
    Withheld {
        /// Age of the last healthy tick, ns; `None` if the loop never was healthy.
        age_ns: Option<u64>,
    },
}

/// Pings systemd's watchdog while the loop is healthy.
#[derive(Debug)]
pub struct Watchdog {
    notifier: Notifier,
    interval_ns: u64,
    max_age_ns: u64,
    health: Arc<LoopHealth>,
    withheld_log: RateLimited,
}

impl Watchdog {
    /// The watchdog systemd asked for (WATCHDOG_USEC), or `None` when it asked for none.
    pub fn from_env(
        notifier: Notifier,
        health: Arc<LoopHealth>,
        loop_period_ns: u64,
    ) -> Option<Self> {
        let usec = std::env::var("WATCHDOG_USEC").ok();
        let pid = std::env::var("WATCHDOG_PID").ok();
        let timeout = watchdog_timeout_ns(usec.as_deref(), pid.as_deref(), std::process::id())?;
        Some(Self::new(notifier, timeout, health, loop_period_ns))
    }

    /// Pings every `timeout_ns / 2`, if a healthy tick happened within that interval (or two
    /// loop periods, when those are longer).
    pub fn new(
        notifier: Notifier,
        timeout_ns: u64,
        health: Arc<LoopHealth>,
        loop_period_ns: u64,
    ) -> Self {
        let interval_ns = (timeout_ns / 2).max(1);
        let max_age_ns = interval_ns.max(loop_period_ns.saturating_mul(2));
        if max_age_ns >= timeout_ns {
            tracing::warn!(
                timeout_ms = timeout_ns / 1_000_000,
                loop_period_ms = loop_period_ns / 1_000_000,
                "WatchdogSec is shorter than two loop periods: systemd may kill a healthy loop"
            );
        }
        Self {
            notifier,
            interval_ns,
            max_age_ns,
            health,
            withheld_log: RateLimited::new(Duration::from_secs(10)),
        }
    }

    /// How often [`Self::poll`] should run, ns.
    pub fn interval_ns(&self) -> u64 {
        self.interval_ns
    }

    /// Pings if the loop was healthy within the allowed age at `now_ns`.
    pub fn poll(&mut self, now_ns: u64) -> Result<Ping, NotifyError> {
        let age_ns = self
            .health
            .last_healthy_ns()
            .map(|t| now_ns.saturating_sub(t));
        match age_ns {
            Some(age) if age <= self.max_age_ns => {
                self.notifier.watchdog()?;
                Ok(Ping::Sent)
            }
            _ => {
                if let Some(suppressed) = self.withheld_log.allow(now_ns) {
                    tracing::warn!(
                        age_ms = age_ns.map(|a| a / 1_000_000),
                        suppressed,
                        "watchdog ping withheld: the control loop has not been healthy recently"
                    );
                }
                Ok(Ping::Withheld { age_ns })
            }
        }
    }

    /// Polls on its own thread every interval until `stop` is set.
    pub fn spawn(mut self, stop: Arc<AtomicBool>) -> io::Result<JoinHandle<()>> {
        std::thread::Builder::new()
            .stack_size(super::rt::THREAD_STACK_BYTES)
            .name("imcd-watchdog".into())
            .spawn(move || {
                // Short sleeps so a stop request is seen quickly even with a long interval.
                const SLICE_NS: u64 = 50_000_000;
                let mut next = clock::now_ns() + self.interval_ns;
                while !stop.load(Ordering::Acquire) {
                    let now = clock::now_ns();
                    if now < next {
                        clock::sleep_until_ns(next.min(now + SLICE_NS));
                        continue;
                    }
                    if let Err(e) = self.poll(now) {
                        tracing::warn!("{e}");
                    }
                    // After a long stall, resume the cadence from now instead of a burst of pings.
                    next += self.interval_ns;
                    if next <= now {
                        next = now + self.interval_ns;
                    }
                }
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recv(sock: &UnixDatagram) -> String {
        let mut buf = [0u8; 256];
        let n = sock.recv(&mut buf).unwrap();
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    fn listener() -> (tempfile::TempDir, String, UnixDatagram) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify.sock");
        let sock = UnixDatagram::bind(&path).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        (dir, path.to_str().unwrap().to_owned(), sock)
    }

    #[test]
    fn messages_arrive_as_systemd_expects_them() {
        let (_dir, path, sock) = listener();
        let n = Notifier::connect(&path).unwrap();
        n.ready().unwrap();
        n.status("engaged\nat 20 m/s").unwrap();
        n.watchdog().unwrap();
        n.stopping().unwrap();
        assert_eq!(recv(&sock), "READY=1");
        assert_eq!(recv(&sock), "STATUS=engaged at 20 m/s");
        assert_eq!(recv(&sock), "WATCHDOG=1");
        assert_eq!(recv(&sock), "STOPPING=1");
    }

    #[test]
    fn abstract_socket_names_work() {
        let name = format!("imcd-notify-test-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let sock = UnixDatagram::bind_addr(&addr).unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        Notifier::connect(&format!("@{name}"))
            .unwrap()
            .ready()
            .unwrap();
        assert_eq!(recv(&sock), "READY=1");
    }

    #[test]
    fn a_missing_socket_is_an_error_naming_it() {
        let e = Notifier::connect("/nonexistent/notify.sock")
            .unwrap()
            .ready()
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/notify.sock"), "{e}");
    }

    #[test]
    fn watchdog_environment_is_honoured_only_for_us() {
        assert_eq!(
            watchdog_timeout_ns(Some("1000000"), None, 7),
            Some(1_000_000_000)
        );
        assert_eq!(
            watchdog_timeout_ns(Some("1000000"), Some("7"), 7),
            Some(1_000_000_000)
        );
        assert_eq!(watchdog_timeout_ns(Some("1000000"), Some("8"), 7), None);
        assert_eq!(watchdog_timeout_ns(Some("0"), None, 7), None);
        assert_eq!(watchdog_timeout_ns(Some("soon"), None, 7), None);
        assert_eq!(watchdog_timeout_ns(None, None, 7), None);
    }

    #[test]
    fn pings_only_while_the_loop_was_healthy_recently() {
        let (_dir, path, sock) = listener();
        sock.set_nonblocking(true).unwrap();
        let health = Arc::new(LoopHealth::new());
        let ms = 1_000_000;
        // WatchdogSec=1s, loop at 100 Hz: a ping every 500 ms if healthy within 500 ms.
        let mut w = Watchdog::new(
            Notifier::connect(&path).unwrap(),
            1000 * ms,
            health.clone(),
            10 * ms,
        );
        assert_eq!(w.interval_ns(), 500 * ms);
        let t0 = 10_000 * ms;
        assert_eq!(w.poll(t0).unwrap(), Ping::Withheld { age_ns: None });
        health.mark_healthy(t0);
        assert_eq!(w.poll(t0 + 500 * ms).unwrap(), Ping::Sent);
        assert_eq!(
            w.poll(t0 + 501 * ms).unwrap(),
            Ping::Withheld {
                age_ns: Some(501 * ms)
            }
        );
        let mut buf = [0u8; 64];
        let n = sock.recv(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"WATCHDOG=1");
        // Exactly one ping: the withheld polls sent nothing.
        assert_eq!(
            sock.recv(&mut buf).unwrap_err().kind(),
            io::ErrorKind::WouldBlock
        );
    }

    #[test]
    fn long_loop_periods_widen_the_allowed_age() {
        let (_dir, path, _sock) = listener();
        let health = Arc::new(LoopHealth::new());
        let ms = 1_000_000;
        // A 1 Hz loop with WatchdogSec=3s: polls every 1500 ms, but a tick is only due every
        // 1000 ms, so the allowed age is two periods (2000 ms), not the poll interval.
        let mut w = Watchdog::new(
            Notifier::connect(&path).unwrap(),
            3000 * ms,
            health.clone(),
            1000 * ms,
        );
        health.mark_healthy(ms);
        assert_eq!(w.poll(1801 * ms).unwrap(), Ping::Sent);
        assert_eq!(w.poll(2001 * ms).unwrap(), Ping::Sent);
        assert_eq!(
            w.poll(2002 * ms).unwrap(),
            Ping::Withheld {
                age_ns: Some(2001 * ms)
            }
        );
    }

    #[test]
    fn the_watchdog_thread_pings_a_healthy_loop_and_stops() {
        let (_dir, path, sock) = listener();
        let health = Arc::new(LoopHealth::new());
        let stop = Arc::new(AtomicBool::new(false));
        let w = Watchdog::new(
            Notifier::connect(&path).unwrap(),
            20_000_000,
            health.clone(),
            1_000_000,
        );
        let handle = w.spawn(stop.clone()).unwrap();
        sock.set_nonblocking(true).unwrap();
        let mut buf = [0u8; 64];
        // Keep the loop "healthy" until a ping arrives (bounded: fail after 5 s of none).
        let give_up = clock::now_ns() + 5_000_000_000;
        let got = loop {
            health.mark_healthy(clock::now_ns());
            match sock.recv(&mut buf) {
                Ok(n) => break Some(buf[..n].to_vec()),
                Err(_) if clock::now_ns() < give_up => std::thread::sleep(Duration::from_millis(1)),
                Err(_) => break None,
            }
        };
        stop.store(true, Ordering::Release);
        handle.join().unwrap();
        assert_eq!(got.as_deref(), Some(&b"WATCHDOG=1"[..]));
    }
}
