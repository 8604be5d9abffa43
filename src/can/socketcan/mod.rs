//! Linux SocketCAN transport (`CAN_RAW`), one socket per node.
//!
//! - **Filters in the kernel.** The caller's [`RxFilter`] becomes `CAN_RAW_FILTER`, installed
//!   before the socket is bound, so foreign identifiers never reach the process.
//! - **Kernel timestamps.** Every frame carries the kernel's receive time (`SO_TIMESTAMPNS`,
//!   `CLOCK_REALTIME`) in [`Received::t_ns`](crate::can::Received), not the time the process
//!   got round to reading it.
//! - **Error frames** (`CAN_RAW_ERR_FILTER`, mask [`SocketCanConfig::error_mask`]) are decoded
//!   into [`BusEvent::Error`](crate::can::bus::BusEvent) plus state changes (warning, passive,
//!   bus-off, restarted).
//! - **Non-blocking send.** `ENOBUFS`/`EAGAIN` drop the frame and count it; `ENETDOWN` too.
//! - **Interface down/up.** A receive that fails with `ENETDOWN` reports `State(Down)`; the
//!   socket stays bound (the kernel keeps the binding across down/up on vcan and real CAN), and
//!   the receiver polls the interface flags every [`SocketCanConfig::down_poll`] until it is
//!   up again, then reports `State(Active)`. If the interface is unregistered (`ENODEV`; e.g. a
//!   USB adapter unplugged, or `ip link del`) the now unbound socket is closed and reopened by
//!   name once the interface exists again.
//! - **Receive drops** ([`BusStats::rx_dropped`]) are the kernel's count for the socket
//!   (`sk_drops`: frames lost because the receive queue was full), read when the stats are
//!   asked for, not carried on every frame; see *Drop counter* below.
//!
//! # On the `socketcan` crate
//!
//! The socket is the crate's [`CanFdSocket`]: filters, error mask, FD frames and timestamps
//! are set through its [`SocketOptions`](socketcan::SocketOptions), frames are received with
//! `read_frame_with_timestamps` (the async receive; the blocking one is below), error frames are decoded by
//! its [`CanError`](socketcan::CanError) (one cause per class bit, controller status as
//! [`ControllerProblems`](socketcan::errors::ControllerProblems)) and mapped to the
//! transport-neutral [`ErrorReport`](crate::can::bus::ErrorReport) in [`wire`]. What stays
//! here, because the crate lacks it:
//!
//! - **Opening unbound.** The crate's `open` binds at once, so frames arriving between `bind`
//!   and `CAN_RAW_FILTER` would pass unfiltered. The socket is made with `socket2` (the
//!   crate's own socket type), wrapped with `CanFdSocket::from(OwnedFd)`, configured, and only
//!   then bound with a [`CanAddr`](socketcan::CanAddr).
//! - **Tokio registration with `ERROR` interest.** The crate's async socket registers for
//!   readable/writable only: an interface going down raises only `EPOLLERR` (`sk_err =
//!   ENETDOWN`), which a readable wait never sees. It would also own the socket, which here is
//!   shared with the synchronous sender on the control thread.
//! - **Down/up and re-open**, with the interface flags read by `SIOCGIFFLAGS` on the CAN
//!   socket: the crate only knows interface state through netlink, which the shipped unit's
//!   `RestrictAddressFamilies=AF_CAN AF_UNIX` forbids.
//! - **The bus-state machine** (warning, passive, bus-off, restarted; changes only): the crate
//!   decodes one frame, it keeps no state.
//! - **The send**: `send(MSG_DONTWAIT)` (socket2's safe `send_with_flags`) of the kernel's
//!   frame bytes, built in [`wire::kernel_bytes`]. The crate's `write_frame` relies on the
//!   descriptor's `O_NONBLOCK`, which the blocking receive clears; a send must never block
//!   the control thread (a full queue is a dropped frame).
//!
//! # Drop counter
//!
//! The former receive was a hand-written `recvmsg` that also parsed `SO_RXQ_OVFL`, the
//! socket's drop count attached to every frame. The crate's receive does not parse it, and
//! nothing in the daemon needs the count per frame: only [`BusStats`] reports it. The same
//! kernel counter is read on demand with `getsockopt(SO_MEMINFO)` (`SK_MEMINFO_DROPS`), and it
//! is never older than the last frame's. Measured in the VM (TCG, so slow in absolute terms)
//! with `benches/socketcan_rx.rs` (command in the file), 4 runs, 2026-12-17:
//!
//! - 2000 frames into a 4 KiB receive buffer, 11 read: `SO_MEMINFO` says 1989 dropped
//!   (= 2000 - 11), while no frame read carried an `SO_RXQ_OVFL` count (the kernel attaches it
//!   only to frames queued after a drop); the next frame to arrive carried 1989. So the
//!   per-frame count lags until traffic resumes, and reads 0 after a flood followed by silence.
//! - Receive cost per frame: crate 2.8-3.0 µs, hand-written `recvmsg` with `SO_RXQ_OVFL`
//!   2.6-2.9 µs (medians of 200 batches of 100): within the run-to-run spread.
//! - One `getsockopt(SO_MEMINFO)`: 1.0-1.8 µs, paid only when the stats are asked for.
//!
//! So the count is read on demand and the custom `recvmsg` is gone.
//!
//! # Blocking receive (frame-triggered daemon)
//!
//! [`BlockingRx`](crate::can::BlockingRx) reads with one `recvmmsg` of up to [`sys::BATCH`]
//! datagrams, parsing `SO_TIMESTAMPNS` itself (the crate reads one frame per call), so a short
//! batch says the queue is empty. First version: `ppoll`, then `recvmmsg(MSG_DONTWAIT)`; in
//! the icount VM it took the frame-to-command latency p50 from 25 to 24 us and the syscalls
//! per trigger frame from 5 to 3. Now the wait itself is the read while it can be: a blocking
//! `recvmmsg(MSG_WAITFORONE)` under an `SO_RCVTIMEO` that surely ends before the deadline
//! ([`coarse_wait`]: the timeout counts in kernel ticks), `ppoll` for the remainder, so a
//! trigger frame costs one system call in and one out: 2 per trigger (BENCHMARKS.md).
//!
//! `unsafe` blocks in this module: 14 before the move to the crate (`sys.rs` 13: socket,
//! setsockopt, bind, recvmsg and its control messages, send, if_nametoindex, ioctl; `rx.rs`
//! 1), 2 after (the `AsyncFd` registration in `rx.rs`, whose contract is I/O safety of the
//! shared descriptor; the `SIOCGIFFLAGS` ioctl in `sys.rs`), 9 with the blocking receive
//! (`ppoll`, `recvmmsg` and its buffers and control messages in `sys.rs`); still 9 with the
//! blocking read and the `MSG_DONTWAIT` send (both through safe calls: `recvmmsg`'s flags,
//! socket2's `send_with_flags`, `set_read_timeout`, `set_nonblocking`). Counted with
//! `grep -o 'unsafe [{]' src/can/socketcan/*.rs`.

mod coarse_wait;
mod rx;
mod sys;
pub mod wire;

use std::os::fd::{AsRawFd, RawFd};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::Duration;

use socketcan::{CanFdSocket, Socket as _};

use crate::can::bus::{err_class, Bus, BusError, BusStats, BusTx, Counters, RxFilter, SendOutcome};
use crate::can::frame::Frame;

pub use rx::SocketCanRx;

/// How to open a SocketCAN node.
#[derive(Clone, Debug)]
pub struct SocketCanConfig {
    /// Interface name, e.g. `can0`, `vcan0`.
    pub iface: String,
    /// Frames to receive (kernel filter). At most 512 identifiers (`CAN_RAW_FILTER_MAX`).
    pub filter: RxFilter,
    /// Error classes to receive as error frames ([`err_class`] bits).
    pub error_mask: u32,
    /// How often a receiver whose interface is down checks whether it is back.
    pub down_poll: Duration,
}

impl SocketCanConfig {
    /// All frames, the default error classes, 100 ms down-poll.
    pub fn new(iface: impl Into<String>) -> Self {
        SocketCanConfig {
            iface: iface.into(),
            filter: RxFilter::All,
            error_mask: err_class::DEFAULT_MASK,
            down_poll: Duration::from_millis(100),
        }
    }

    /// The same with a receive filter.
    pub fn with_filter(mut self, filter: RxFilter) -> Self {
        self.filter = filter;
        self
    }
}

/// An open SocketCAN node. Implements [`Bus`]; [`split`](Bus::split) it into
/// [`SocketCanTx`] and [`SocketCanRx`].
pub struct SocketCanBus {
    tx: SocketCanTx,
    rx: SocketCanRx,
}

/// What both halves share: the socket (replaced if the interface is re-created) and counters.
struct Shared {
    cfg: SocketCanConfig,
    /// `None` while the interface is gone.
    sock: RwLock<Option<Arc<CanFdSocket>>>,
    counters: Counters,
    /// Kernel drop counts of sockets closed before the current one.
    drops_base: AtomicU64,
}

impl Shared {
    fn sock(&self) -> RwLockReadGuard<'_, Option<Arc<CanFdSocket>>> {
        // The guarded value is a plain Option swap: a panic elsewhere cannot leave it torn.
        self.sock.read().unwrap_or_else(|p| p.into_inner())
    }
    fn sock_mut(&self) -> RwLockWriteGuard<'_, Option<Arc<CanFdSocket>>> {
        self.sock.write().unwrap_or_else(|p| p.into_inner())
    }
    fn io(&self, op: &'static str, source: std::io::Error) -> BusError {
        BusError::Io {
            iface: self.cfg.iface.clone(),
            op,
            source,
        }
    }

    /// Closes the current socket (the interface is gone), keeping its drop count.
    fn close(&self) {
        let mut sock = self.sock_mut();
        if let Some(s) = sock.take() {
            self.drops_base.fetch_add(drops_of(&s), Ordering::Relaxed);
        }
    }

    /// The counters, with the kernel's receive drops read now (`SO_MEMINFO`) rather than
    /// carried on every frame: see the module doc.
    fn stats(&self) -> BusStats {
        let sock = self.sock();
        let mut s = self.counters.snapshot();
        s.rx_dropped =
            self.drops_base.load(Ordering::Relaxed) + sock.as_deref().map_or(0, drops_of);
        s
    }
}

/// A socket's receive drops; 0 if the kernel will not tell (`SO_MEMINFO` is in every kernel
/// since 4.6, so this is only a closed race with the interface vanishing).
fn drops_of(sock: &CanFdSocket) -> u64 {
    sys::rx_drops(sock).ok().flatten().map_or(0, u64::from)
}

/// Opens the socket as configured, mapping failures to errors that name the interface.
/// Returns the socket and the interface index it is bound to.
fn open_socket(cfg: &SocketCanConfig) -> Result<(CanFdSocket, u32), BusError> {
    let filters = wire::kernel_filters(&cfg.filter);
    if let Some(f) = &filters {
        let max = libc::CAN_RAW_FILTER_MAX as usize;
        if f.len() > max {
            return Err(BusError::TooManyFilters {
                iface: cfg.iface.clone(),
                n: f.len(),
                max,
            });
        }
    }
    sys::open(&cfg.iface, filters.as_deref(), cfg.error_mask).map_err(|e| match e {
        sys::OpenError::NoSuchInterface => BusError::NoSuchInterface {
            iface: cfg.iface.clone(),
        },
        sys::OpenError::NotCan => BusError::Io {
            iface: cfg.iface.clone(),
            op: "bind (not a CAN interface)",
            source: std::io::Error::from_raw_os_error(libc::ENODEV),
        },
        sys::OpenError::Io(op, source) => BusError::Io {
            iface: cfg.iface.clone(),
            op,
            source,
        },
    })
}

impl SocketCanBus {
    /// Opens `cfg.iface`. Needs no async runtime (the receiver registers with tokio on its
    /// first `recv`). An interface that exists but is down opens fine; the receiver's first
    /// event is then `State(Down)`.
    pub fn open(cfg: SocketCanConfig) -> Result<Self, BusError> {
        let (fd, ifindex) = open_socket(&cfg)?;
        let up = sys::iface_up(&fd, &cfg.iface).map_err(|e| BusError::Io {
            iface: cfg.iface.clone(),
            op: "ioctl(SIOCGIFFLAGS)",
            source: e,
        })?;
        let fd = Arc::new(fd);
        let shared = Arc::new(Shared {
            cfg,
            sock: RwLock::new(Some(fd.clone())),
            counters: Counters::default(),
            drops_base: AtomicU64::new(0),
        });
        Ok(SocketCanBus {
            tx: SocketCanTx {
                shared: shared.clone(),
            },
            rx: SocketCanRx::new(shared, fd, ifindex, up),
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.tx.shared.cfg.iface
    }
}

impl Bus for SocketCanBus {
    type Tx = SocketCanTx;
    type Rx = SocketCanRx;
    fn split(self) -> (SocketCanTx, SocketCanRx) {
        (self.tx, self.rx)
    }
}

/// Sending half: a `send(MSG_DONTWAIT)` of the kernel's frame bytes on the node's socket, from
/// any thread.
#[derive(Clone)]
pub struct SocketCanTx {
    shared: Arc<Shared>,
}

impl SocketCanTx {
    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.shared.cfg.iface
    }
}

impl BusTx for SocketCanTx {
    fn try_send(&self, frame: &Frame) -> Result<SendOutcome, BusError> {
        let (bytes, len) = wire::kernel_bytes(frame);
        let sock = self.shared.sock();
        let outcome = match sock.as_ref() {
            None => SendOutcome::Dropped(crate::can::bus::DropReason::Down),
            // Never blocks, whatever the descriptor's O_NONBLOCK says (the blocking receive
            // clears it): a full queue is a dropped frame, not a stalled loop.
            Some(s) => match s
                .as_raw_socket()
                .send_with_flags(&bytes[..len], libc::MSG_DONTWAIT)
            {
                Ok(n) if n == len => SendOutcome::Sent,
                Ok(_) => {
                    return Err(self
                        .shared
                        .io("send (short write)", std::io::ErrorKind::WriteZero.into()))
                }
                Err(e) => match e.raw_os_error().and_then(wire::send_errno) {
                    Some(reason) => SendOutcome::Dropped(reason),
                    None => return Err(self.shared.io("send", e)),
                },
            },
        };
        Ok(self.shared.counters.count_send(outcome))
    }

    fn stats(&self) -> BusStats {
        self.shared.stats()
    }
}

/// A shared socket as tokio's `AsyncFd` wants it.
struct FdRef(Arc<CanFdSocket>);

impl AsRawFd for FdRef {
    fn as_raw_fd(&self) -> RawFd {
        self.0.as_raw_fd()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::bus::{BusEvent, BusRx, BusState};
    use std::os::fd::OwnedFd;
    use std::os::unix::net::UnixDatagram;

    /// A node whose socket is one end of a Unix datagram pair instead of CAN_RAW (this
    /// kernel has no CAN): the crate's send and receive, the decoding and the counters all
    /// run as on a CAN socket; the peer end plays the kernel. The interface state paths need
    /// a real interface and are in the vcan suite.
    fn node_on_a_pair() -> (SocketCanTx, SocketCanRx, UnixDatagram) {
        let (ours, kernel) = UnixDatagram::pair().unwrap();
        ours.set_nonblocking(true).unwrap();
        let sock = Arc::new(CanFdSocket::from(OwnedFd::from(ours)));
        // Kernel receive stamps on the pair too, as on CAN_RAW.
        socketcan::SocketOptions::set_recv_timestamp(&*sock, true).unwrap();
        let shared = Arc::new(Shared {
            cfg: SocketCanConfig::new("pair0"),
            sock: RwLock::new(Some(sock.clone())),
            counters: Counters::default(),
            drops_base: AtomicU64::new(0),
        });
        let tx = SocketCanTx {
            shared: shared.clone(),
        };
        (tx, SocketCanRx::new(shared, sock, 1, true), kernel)
    }

    /// `struct can_frame` / `struct canfd_frame` bytes (linux/can.h): can_id (host order),
    /// len, flags, 2 reserved, data.
    fn kernel_bytes(can_id: u32, flags: u8, data: &[u8], fd: bool) -> Vec<u8> {
        let mut b = vec![0u8; if fd { 72 } else { 16 }];
        b[0..4].copy_from_slice(&can_id.to_ne_bytes());
        b[4] = data.len() as u8;
        b[5] = flags;
        b[8..8 + data.len()].copy_from_slice(data);
        b
    }

    #[test]
    fn sent_frames_have_the_kernel_layout() {
        let (tx, _rx, kernel) = node_on_a_pair();
        let mut got = [0u8; 128];
        for (frame, bytes) in [
            (
                Frame::standard(0x123, &[0xDE, 0xAD]).unwrap(),
                kernel_bytes(0x123, 0, &[0xDE, 0xAD], false),
            ),
            (
                Frame::new(0x18DA_F110, true, &[1]).unwrap(),
                kernel_bytes(0x18DA_F110 | 0x8000_0000, 0, &[1], false),
            ),
            (
                Frame::remote(0x7FF, false, 3).unwrap(),
                // For a remote frame the length byte is the requested DLC, no data.
                {
                    let mut b = kernel_bytes(0x7FF | 0x4000_0000, 0, &[], false);
                    b[4] = 3;
                    b
                },
            ),
            (
                Frame::fd(0x42, false, &[7; 12], true, true).unwrap(),
                // FDF | BRS | ESI.
                kernel_bytes(0x42, 0x04 | 0x01 | 0x02, &[7; 12], true),
            ),
        ] {
            assert_eq!(tx.try_send(&frame).unwrap(), SendOutcome::Sent);
            let n = kernel.recv(&mut got).unwrap();
            assert_eq!(&got[..n], &bytes[..], "{frame:?}");
        }
        assert_eq!(tx.stats().sent, 4);
    }

    #[tokio::test]
    async fn received_datagrams_become_events_and_garbage_is_counted() {
        let (_tx, mut rx, kernel) = node_on_a_pair();
        kernel
            .send(&kernel_bytes(0x123, 0, &[1, 2], false))
            .unwrap();
        kernel.send(&[0u8; 20]).unwrap(); // no frame size: skipped, counted
        kernel
            .send(&kernel_bytes(0x2000_0040, 0, &[0; 8], false)) // bus-off
            .unwrap();
        kernel
            .send(&kernel_bytes(0x8000_1234, 0x04 | 0x01, &[9; 16], true))
            .unwrap();
        let mut evs = Vec::new();
        for _ in 0..4 {
            evs.push(rx.recv().await.unwrap());
        }
        let BusEvent::Frame(r) = evs[0] else {
            panic!("{evs:?}")
        };
        assert_eq!(r.frame, Frame::standard(0x123, &[1, 2]).unwrap());
        assert!(r.t_ns > 0);
        assert!(
            matches!(evs[1], BusEvent::Error(e) if e.classes == err_class::BUSOFF),
            "{evs:?}"
        );
        assert_eq!(evs[2], BusEvent::State(BusState::BusOff));
        let BusEvent::Frame(r) = evs[3] else {
            panic!("{evs:?}")
        };
        assert_eq!(
            r.frame,
            Frame::fd(0x1234, true, &[9; 16], true, false).unwrap()
        );
        let s = rx.stats();
        assert_eq!(
            (s.received, s.error_frames, s.rx_malformed, s.rx_dropped),
            (2, 1, 1, 0),
            "{s:?}"
        );
        assert_eq!(rx.state(), BusState::BusOff);
    }

    // A long wait blocks in the read itself (the descriptor turns blocking, SO_RCVTIMEO set),
    // takes a frame that arrives during it, and times out no earlier than asked; the send
    // on the same, now blocking, descriptor still never blocks: a full queue drops.
    #[test]
    fn a_long_wait_blocks_in_the_read_and_the_send_still_never_blocks() {
        use crate::can::bus::BlockingRx;
        let (tx, mut rx, kernel) = node_on_a_pair();
        let sock = tx.shared.sock().clone().expect("open");
        assert!(sock.nonblocking().unwrap());
        let k = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(60));
            kernel.send(&kernel_bytes(0x9, 0, &[1], false)).unwrap();
            kernel
        });
        let ev = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert!(
            matches!(ev, Some(BusEvent::Frame(r)) if r.frame.id() == 0x9),
            "{ev:?}"
        );
        let kernel = k.join().unwrap();
        assert!(!sock.nonblocking().unwrap(), "the wait blocked in the read");
        assert!(sock.read_timeout().unwrap().is_some());
        let t = std::time::Instant::now();
        assert_eq!(rx.recv_timeout(Duration::from_millis(300)).unwrap(), None);
        assert!(
            t.elapsed() >= Duration::from_millis(300),
            "{:?}",
            t.elapsed()
        );
        // The peer reads nothing: its queue fills, and every further send is a drop.
        let (done_tx, done_rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let f = Frame::standard(0x100, &[0; 6]).unwrap();
            let outcomes: Vec<_> = (0..2000).map(|_| tx.try_send(&f).unwrap()).collect();
            done_tx.send(outcomes).unwrap();
        });
        let outcomes = done_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("try_send blocked on a full queue");
        assert!(outcomes.contains(&SendOutcome::Sent));
        assert!(outcomes.contains(&SendOutcome::Dropped(
            crate::can::bus::DropReason::QueueFull
        )));
        drop(kernel);
    }

    #[test]
    fn blocking_receive_reads_what_is_queued_then_waits_up_to_the_timeout() {
        use crate::can::bus::BlockingRx;
        let (_tx, mut rx, kernel) = node_on_a_pair();
        let t = std::time::Instant::now();
        assert_eq!(rx.recv_timeout(Duration::from_millis(30)).unwrap(), None);
        assert!(
            t.elapsed() >= Duration::from_millis(30),
            "{:?}",
            t.elapsed()
        );
        for i in 0..3u8 {
            kernel
                .send(&kernel_bytes(0x100 + u32::from(i), 0, &[i], false))
                .unwrap();
        }
        kernel.send(&[0u8; 20]).unwrap(); // no frame size: skipped, counted
        kernel
            .send(&kernel_bytes(0x2000_0040, 0, &[0; 8], false)) // bus-off
            .unwrap();
        let mut ids = Vec::new();
        while let Some(ev) = rx.recv_timeout(Duration::ZERO).unwrap() {
            ids.push(match ev {
                BusEvent::Frame(r) => r.frame.id(),
                BusEvent::State(BusState::BusOff) => 0xB0FF,
                _ => 0xE,
            });
        }
        assert_eq!(ids, [0x100, 0x101, 0x102, 0xE, 0xB0FF]);
        assert_eq!(
            rx.queue_high_water(),
            5,
            "five datagrams were queued at once"
        );
        assert_eq!(rx.stats().rx_malformed, 1);
        // A frame sent while the receiver waits wakes it.
        let k = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            kernel.send(&kernel_bytes(0x7, 0, &[], false)).unwrap();
            kernel
        });
        let ev = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert!(
            matches!(ev, Some(BusEvent::Frame(r)) if r.frame.id() == 0x7),
            "{ev:?}"
        );
        let kernel = k.join().unwrap();
        // The time is the kernel's receive stamp, not the read's: 50 ms older here.
        kernel.send(&kernel_bytes(0x8, 0, &[], false)).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        let read_ns = rx::unix_ns(std::time::SystemTime::now());
        let Some(BusEvent::Frame(r)) = rx.recv_timeout(Duration::ZERO).unwrap() else {
            panic!("the frame sent 50 ms ago")
        };
        assert!(read_ns - r.t_ns >= 50_000_000, "{} ns", read_ns - r.t_ns);
        assert_eq!(rx.stats().received, 5);
    }

    #[test]
    fn missing_interface_is_named_in_the_error() {
        for name in ["imcd-nosuch0", "", "a-name-longer-than-ifnamsiz"] {
            let err = SocketCanBus::open(SocketCanConfig::new(name))
                .err()
                .expect("opening a missing interface must fail");
            assert!(
                matches!(&err, BusError::NoSuchInterface { iface } if iface == name),
                "{err}"
            );
            assert!(err.to_string().contains(&format!("{name:?}")), "{err}");
        }
    }

    #[test]
    fn too_many_filters_are_refused_before_any_syscall() {
        let ids = (0..513).map(crate::can::bus::FrameId::standard).collect();
        let err = SocketCanBus::open(SocketCanConfig::new("vcan0").with_filter(RxFilter::Ids(ids)))
            .err()
            .expect("513 filters must be refused");
        assert!(
            matches!(err, BusError::TooManyFilters { n: 513, .. }),
            "{err}"
        );
    }
}
