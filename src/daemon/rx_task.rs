//! The receive thread: a current-thread tokio runtime that takes frames from the bus and hands
//! them to the loop thread through a bounded, preallocated channel (no lock on the hot path,
//! no allocation per frame; a full channel drops and counts frames). Timer mode, and frame
//! mode over a receiver that can only be awaited; otherwise frame mode receives on the loop
//! thread ([`super::frame_source`]) with the same [`Link`].
//!
//! The bus state does not travel in that channel: it is published in an atomic beside it
//! ([`RxShared::bus`]), so a bus-off or a lost interface behind a full channel is never lost
//! with the frames. Receive errors are classified: a transient one (interrupted, no buffer
//! space) is counted and logged; one that says the interface is gone reports the bus Down
//! until frames (or an error-active state) arrive again. Both are logged rate-limited.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use crate::can::bus::{BusEvent, BusRx, BusState};
use crate::can::{BusError, Received};
use crate::safety::BusHealth;

use super::clock;
use super::logging::RateLimited;

/// Pause after a receive error that says the interface is gone, so a transport that keeps
/// failing at once cannot spin the thread.
pub(crate) const GONE_BACKOFF: Duration = Duration::from_millis(10);

/// What the receive thread shares with the loop thread besides the frame channel.
#[derive(Debug)]
pub(crate) struct RxShared {
    /// Frames dropped because the channel was full.
    pub drops: AtomicU64,
    /// Receive errors since start.
    pub errors: AtomicU64,
    /// The latest bus health ([`health_code`]).
    bus: AtomicU8,
    /// False once the receive thread has ended (for any reason, a panic included).
    alive: AtomicBool,
}

impl RxShared {
    pub(crate) fn new() -> Self {
        RxShared {
            drops: AtomicU64::new(0),
            errors: AtomicU64::new(0),
            bus: AtomicU8::new(health_code(BusHealth::Ok)),
            alive: AtomicBool::new(true),
        }
    }

    /// The latest bus health the receive thread saw.
    pub(crate) fn bus(&self) -> BusHealth {
        match self.bus.load(Ordering::Acquire) {
            1 => BusHealth::BusOff,
            2 => BusHealth::Down,
            _ => BusHealth::Ok,
        }
    }

    /// False once the receive thread has ended.
    pub(crate) fn alive(&self) -> bool {
        self.alive.load(Ordering::Acquire)
    }

    fn publish(&self, h: BusHealth) {
        self.bus.store(health_code(h), Ordering::Release);
    }
}

fn health_code(h: BusHealth) -> u8 {
    match h {
        BusHealth::Ok => 0,
        BusHealth::BusOff => 1,
        BusHealth::Down => 2,
    }
}

fn health_of(s: BusState) -> BusHealth {
    match s {
        BusState::BusOff => BusHealth::BusOff,
        BusState::Down => BusHealth::Down,
        BusState::Active | BusState::ErrorWarning | BusState::ErrorPassive => BusHealth::Ok,
    }
}

/// What a receive error means for the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RxErrorKind {
    /// Retrying is expected to work (interrupted, out of buffers, would block).
    Transient,
    /// The interface or the transport is gone: the bus is Down until frames flow again.
    Gone,
}

/// Classifies a receive error.
pub(crate) fn classify(e: &BusError) -> RxErrorKind {
    match e {
        BusError::Io { source, .. } => match source.raw_os_error() {
            Some(libc::EINTR | libc::EAGAIN | libc::ENOBUFS | libc::ENOMEM | libc::ETIMEDOUT) => {
                RxErrorKind::Transient
            }
            _ => RxErrorKind::Gone,
        },
        BusError::Injected => RxErrorKind::Transient,
        BusError::NoSuchInterface { .. } | BusError::TooManyFilters { .. } | BusError::Closed => {
            RxErrorKind::Gone
        }
    }
}

/// Marks the receive thread ended when dropped, however the thread ends.
struct AliveGuard(Arc<RxShared>);

impl Drop for AliveGuard {
    fn drop(&mut self) {
        self.0.alive.store(false, Ordering::Release);
    }
}

/// Starts the receive thread. `stamp` maps the transport's receive timestamps to
/// CLOCK_MONOTONIC ns. The thread ends when `stop` is set or the loop's end of the channel
/// is gone.
pub(crate) fn spawn<R: BusRx>(
    mut rx: R,
    frames: SyncSender<Received>,
    stop: Arc<AtomicBool>,
    shared: Arc<RxShared>,
    stamp: fn(u64) -> u64,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .stack_size(super::rt::THREAD_STACK_BYTES)
        .name("imcd-rx".into())
        .spawn(move || {
            let _alive = AliveGuard(shared.clone());
            let rt = match tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    tracing::error!("cannot start the receive runtime: {e}");
                    return;
                }
            };
            rt.block_on(async move {
                let mut link = Link::new(shared);
                // Wakes the task so a stop request is seen while the bus is silent.
                let mut tick = tokio::time::interval(Duration::from_millis(20));
                loop {
                    tokio::select! {
                        _ = tick.tick() => {
                            if stop.load(Ordering::Acquire) {
                                break;
                            }
                        }
                        ev = rx.recv() => {
                            let frame = match ev {
                                Ok(ev) => link.event(ev),
                                Err(e) => {
                                    if link.error(&e) == RxErrorKind::Gone {
                                        tokio::time::sleep(GONE_BACKOFF).await;
                                    }
                                    None
                                }
                            };
                            let Some(r) = frame else { continue };
                            let r = Received { frame: r.frame, t_ns: stamp(r.t_ns) };
                            match frames.try_send(r) {
                                Ok(()) => {}
                                Err(TrySendError::Full(_)) => {
                                    link.shared.drops.fetch_add(1, Ordering::Relaxed);
                                }
                                Err(TrySendError::Disconnected(_)) => break,
                            }
                        }
                    }
                }
            });
        })
}

/// The receive side's view of the bus: the transport's last reported state and whether a
/// receive error said the interface is gone. Used by the receive thread and, in frame mode
/// over a [`crate::can::BlockingRx`], by the control thread ([`super::frame_source`]).
pub(crate) struct Link {
    shared: Arc<RxShared>,
    transport: BusHealth,
    gone: bool,
    log: RateLimited,
}

impl Link {
    pub(crate) fn new(shared: Arc<RxShared>) -> Self {
        Link {
            shared,
            transport: BusHealth::Ok,
            gone: false,
            log: RateLimited::new(Duration::from_secs(1)),
        }
    }

    fn publish(&self) {
        self.shared.publish(if self.gone {
            BusHealth::Down
        } else {
            self.transport
        });
    }

    /// Takes one event; returns the frame to hand on, if it is one.
    pub(crate) fn event(&mut self, ev: BusEvent) -> Option<Received> {
        let state = match ev {
            BusEvent::Frame(r) => {
                self.recovered();
                return Some(r);
            }
            BusEvent::State(s) => s,
            BusEvent::Restarted => BusState::Active,
            BusEvent::Error(e) => e.state()?,
        };
        let new = health_of(state);
        if new == BusHealth::Ok {
            self.recovered();
        }
        if new != self.transport {
            tracing::warn!(?state, "CAN bus state changed");
        }
        self.transport = new;
        self.publish();
        None
    }

    fn recovered(&mut self) {
        if self.gone {
            self.gone = false;
            tracing::info!("CAN receive works again");
            self.publish();
        }
    }

    /// Takes one receive error; returns its kind.
    pub(crate) fn error(&mut self, e: &BusError) -> RxErrorKind {
        self.shared.errors.fetch_add(1, Ordering::Relaxed);
        let kind = classify(e);
        if kind == RxErrorKind::Gone && !self.gone {
            self.gone = true;
            self.publish();
        }
        if let Some(suppressed) = self.log.allow(clock::now_ns()) {
            match kind {
                RxErrorKind::Transient => {
                    tracing::warn!(suppressed, "CAN receive failed (transient, retrying): {e}")
                }
                RxErrorKind::Gone => {
                    tracing::error!(
                        suppressed,
                        "CAN receive failed, bus down until frames arrive: {e}"
                    )
                }
            }
        }
        kind
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn io(errno: i32) -> BusError {
        BusError::Io {
            iface: "can0".into(),
            op: "recv",
            source: std::io::Error::from_raw_os_error(errno),
        }
    }

    #[test]
    fn errors_are_transient_or_gone() {
        for e in [libc::EINTR, libc::EAGAIN, libc::ENOBUFS, libc::ENOMEM] {
            assert_eq!(classify(&io(e)), RxErrorKind::Transient, "{e}");
        }
        for e in [libc::ENODEV, libc::ENXIO, libc::ENETDOWN, libc::EBADF] {
            assert_eq!(classify(&io(e)), RxErrorKind::Gone, "{e}");
        }
        assert_eq!(classify(&BusError::Closed), RxErrorKind::Gone);
        assert_eq!(classify(&BusError::Injected), RxErrorKind::Transient);
    }

    #[test]
    fn gone_is_down_until_a_frame_or_an_active_state() {
        let shared = Arc::new(RxShared::new());
        let mut link = Link::new(shared.clone());
        link.error(&io(libc::EINTR));
        assert_eq!(shared.bus(), BusHealth::Ok);
        link.error(&io(libc::ENODEV));
        assert_eq!(shared.bus(), BusHealth::Down);
        let f = crate::can::Frame::standard(1, &[]).unwrap();
        assert!(link
            .event(BusEvent::Frame(Received { frame: f, t_ns: 0 }))
            .is_some());
        assert_eq!(shared.bus(), BusHealth::Ok);
        link.event(BusEvent::State(BusState::BusOff));
        assert_eq!(shared.bus(), BusHealth::BusOff);
        // A frame says receiving works, not that the controller is back on the bus.
        link.event(BusEvent::Frame(Received { frame: f, t_ns: 0 }));
        assert_eq!(shared.bus(), BusHealth::BusOff);
        link.error(&io(libc::ENODEV));
        assert_eq!(shared.bus(), BusHealth::Down);
        link.event(BusEvent::Restarted);
        assert_eq!(shared.bus(), BusHealth::Ok);
        assert_eq!(shared.errors.load(Ordering::Relaxed), 3);
    }
}
