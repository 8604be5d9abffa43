//! The receiving half of a SocketCAN node: frames, error frames, and interface down/up.

use std::collections::VecDeque;
use std::io;
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use socketcan::{CanAnyFrame, CanFdSocket, CanTimestamps, Socket as _};

use tokio::io::unix::AsyncFd;
use tokio::io::Interest;

use super::wire::{self, Decoded, RecvFailure};
use super::{coarse_wait, open_socket, sys, FdRef, Shared};
use crate::can::bus::{
    error_events, BlockingRx, BusError, BusEvent, BusRx, BusState, BusStats, Counters,
};
use crate::can::frame::Received;

/// Receiving half of a [`SocketCanBus`](super::SocketCanBus).
pub struct SocketCanRx {
    shared: Arc<Shared>,
    /// The socket this receiver reads (`None` while the interface is gone).
    fd: Option<Arc<CanFdSocket>>,
    /// Index of the interface `fd` is bound to; a different index for the same name means the
    /// interface was re-created and `fd` is stale.
    ifindex: u32,
    /// `fd` registered with tokio; created on first use so that opening needs no runtime.
    afd: Option<AsyncFd<FdRef>>,
    /// True from an `ENETDOWN`/`ENODEV` until the interface is seen up again.
    down: bool,
    /// Last state reported.
    state: BusState,
    /// Events decoded but not yet returned (an error frame can mean several).
    pending: VecDeque<BusEvent>,
    /// Blocking receive: the last read found the socket empty (wait before reading again).
    drained: bool,
    /// Blocking receive: frames read since the socket was last seen empty.
    run: u64,
    /// Blocking receive: the longest such run (the receive queue's high-water, in frames).
    high_water: u64,
    /// Blocking receive while down: when to look at the interface next.
    next_up_check: Option<Instant>,
    /// Blocking receive: the last batch read came back short (the queue was empty then).
    fresh_empty: bool,
    /// Blocking receive: the buffers of one `recvmmsg`, allocated once.
    batch: Box<sys::Batch>,
    /// Blocking receive: the socket's state for reads that block ([`coarse_wait`]).
    coarse: Coarse,
}

/// What the blocking receive did to the descriptor so that a read can block under
/// `SO_RCVTIMEO` ([`coarse_wait`]); reset with the socket.
#[derive(Debug, Default)]
struct Coarse {
    /// The kernel tick `SO_RCVTIMEO` counts in, once measured; zero when it cannot be used
    /// (every wait is then `ppoll`).
    tick: Option<Duration>,
    /// The `SO_RCVTIMEO` set now.
    timeout: Option<Duration>,
    /// `O_NONBLOCK` was cleared (the send passes `MSG_DONTWAIT` itself; the async receive
    /// sets it back).
    blocking: bool,
}

pub(super) fn unix_ns(t: SystemTime) -> u64 {
    t.duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

impl SocketCanRx {
    pub(super) fn new(shared: Arc<Shared>, fd: Arc<CanFdSocket>, ifindex: u32, up: bool) -> Self {
        let mut pending = VecDeque::new();
        if !up {
            pending.push_back(BusEvent::State(BusState::Down));
        }
        SocketCanRx {
            shared,
            fd: Some(fd),
            ifindex,
            afd: None,
            down: !up,
            state: if up { BusState::Active } else { BusState::Down },
            pending,
            drained: false,
            run: 0,
            high_water: 0,
            next_up_check: None,
            fresh_empty: false,
            batch: sys::Batch::new(),
            coarse: Coarse::default(),
        }
    }

    /// The last state reported (or about to be: pending events included).
    pub fn state(&self) -> BusState {
        self.state
    }

    /// Reads one datagram (waiting for it) and queues the events it means.
    async fn read_one(&mut self) -> Result<(), BusError> {
        if self.coarse.blocking {
            if let Some(fd) = &self.fd {
                fd.set_nonblocking(true)
                    .map_err(|e| self.shared.io("fcntl(O_NONBLOCK)", e))?;
            }
            self.coarse = Coarse::default();
        }
        if self.afd.is_none() {
            let Some(fd) = self.fd.clone() else {
                self.go_down(true);
                return Ok(());
            };
            // ERROR interest too: an interface going down only raises EPOLLERR (sk_err =
            // ENETDOWN), which plain readable() would never wake for.
            // SAFETY: FdRef holds an Arc of the OwnedFd, so the descriptor stays open and the
            // same for as long as the AsyncFd lives.
            let afd = unsafe {
                AsyncFd::register_with_interest(FdRef(fd), Interest::READABLE | Interest::ERROR)
            }
            .map_err(|e| self.shared.io("register with tokio", e.into()))?;
            self.afd = Some(afd);
        }
        let Some(afd) = self.afd.as_ref() else {
            return Ok(());
        };
        let res = loop {
            let mut guard = afd
                .ready(Interest::READABLE | Interest::ERROR)
                .await
                .map_err(|e| self.shared.io("poll", e))?;
            match guard.try_io(|inner| inner.get_ref().0.read_frame_with_timestamps()) {
                Ok(r) => break r,
                Err(_would_block) => continue,
            }
        };
        self.took(res)
    }

    /// Queues the events of one read's result (a frame, an error frame, down or gone).
    fn took(&mut self, res: io::Result<(CanAnyFrame, CanTimestamps)>) -> Result<(), BusError> {
        match res {
            Ok((frame, ts)) => self.on_frame(frame, ts),
            // A datagram that is no frame (wrong size) or whose control messages did not fit:
            // consumed and counted, as the kernel would never send one to a CAN_RAW socket.
            Err(e) if e.raw_os_error().is_none() && e.kind() == io::ErrorKind::InvalidData => {
                Counters::bump(&self.shared.counters.rx_malformed)
            }
            Err(e) => match e.raw_os_error().map(wire::recv_errno) {
                Some(RecvFailure::Retry) => {}
                Some(RecvFailure::Down) => {
                    tracing::warn!(iface = %self.shared.cfg.iface, "CAN interface down");
                    self.go_down(false);
                }
                Some(RecvFailure::Gone) => {
                    tracing::warn!(iface = %self.shared.cfg.iface, "CAN interface gone");
                    self.go_down(true);
                }
                _ => return Err(self.shared.io("recv", e)),
            },
        }
        Ok(())
    }

    fn on_frame(&mut self, frame: CanAnyFrame, ts: CanTimestamps) {
        // The kernel always sends SCM_TIMESTAMPNS once SO_TIMESTAMPNS is on; reading time is
        // only a fallback so that a frame is never lost for want of a stamp.
        let t_ns = unix_ns(ts.socket.unwrap_or_else(SystemTime::now));
        self.on_frame_at(frame, t_ns);
    }

    /// Queues the events of one datagram received at `t_ns` (ns since the Unix epoch).
    fn on_frame_at(&mut self, frame: CanAnyFrame, t_ns: u64) {
        let c = &self.shared.counters;
        match wire::decode(frame) {
            Decoded::Frame(frame) => {
                Counters::bump(&c.received);
                self.pending
                    .push_back(BusEvent::Frame(Received { frame, t_ns }));
            }
            Decoded::Error(frame) => {
                Counters::bump(&c.error_frames);
                let (report, causes) = wire::error_report(frame, t_ns);
                tracing::debug!(iface = %self.shared.cfg.iface, %report, %causes);
                self.state = error_events(report, self.state, &mut self.pending);
            }
            Decoded::Malformed => Counters::bump(&c.rx_malformed),
        }
    }

    /// Marks the interface down; with `gone`, also closes the (now unbound) socket, which
    /// would otherwise receive from every CAN interface.
    fn go_down(&mut self, gone: bool) {
        if gone {
            self.afd = None;
            self.fd = None;
            self.coarse = Coarse::default();
            self.shared.close();
        }
        if !self.down {
            self.down = true;
            self.state = BusState::Down;
            self.pending.push_back(BusEvent::State(BusState::Down));
        }
    }

    /// Polls until the interface is up again (reopening it if it was re-created), then queues
    /// `State(Active)`.
    async fn wait_up(&mut self) -> Result<(), BusError> {
        while !self.check_up()? {
            tokio::time::sleep(self.shared.cfg.down_poll).await;
        }
        Ok(())
    }

    /// One look at a down interface: reopens the socket if the interface was re-created;
    /// once it is up, queues `State(Active)` and returns true.
    fn check_up(&mut self) -> Result<bool, BusError> {
        let iface = self.shared.cfg.iface.clone();
        match (sys::ifindex(&iface), self.fd.is_some()) {
            (None, true) => self.go_down(true),
            (Some(idx), true) if idx != self.ifindex => self.go_down(true),
            _ => {}
        }
        if self.fd.is_none() {
            match open_socket(&self.shared.cfg) {
                Ok((fd, idx)) => {
                    let fd = Arc::new(fd);
                    *self.shared.sock_mut() = Some(fd.clone());
                    self.fd = Some(fd);
                    self.ifindex = idx;
                    tracing::info!(%iface, "CAN interface re-created: socket reopened");
                }
                Err(BusError::NoSuchInterface { .. }) => {}
                Err(e) => tracing::debug!(%iface, "reopen failed: {e}"),
            }
        }
        if let Some(fd) = &self.fd {
            match sys::iface_up(fd, &iface) {
                Ok(true) => {
                    self.down = false;
                    self.state = BusState::Active;
                    self.next_up_check = None;
                    Counters::bump(&self.shared.counters.down_events);
                    self.pending.push_back(BusEvent::State(BusState::Active));
                    tracing::info!(%iface, "CAN interface up again");
                    return Ok(true);
                }
                Ok(false) => {}
                // Vanished between the index check and the ioctl: next round reopens.
                Err(e) if e.raw_os_error() == Some(libc::ENODEV) => {}
                Err(e) => return Err(self.shared.io("ioctl(SIOCGIFFLAGS)", e)),
            }
        }
        Ok(false)
    }
}

impl SocketCanRx {
    /// Readies `fd` for a read that blocks at most as long as is sure to end within `wait`
    /// ([`coarse_wait::budget`]): `O_NONBLOCK` off, `SO_RCVTIMEO` within the budget. False
    /// when no such read fits (or the socket refuses the settings: then never again on this
    /// socket, and the descriptor is left non-blocking): the caller waits in `ppoll`.
    fn block_within(&mut self, fd: &CanFdSocket, wait: Duration) -> bool {
        let c = &mut self.coarse;
        let tick = *c
            .tick
            .get_or_insert_with(|| sys::timeout_tick(fd).unwrap_or(Duration::ZERO));
        let Some(budget) = coarse_wait::budget(wait, tick) else {
            return false;
        };
        let set = match coarse_wait::retune(c.timeout, budget, tick) {
            None => Ok(()),
            Some(t) => fd.set_read_timeout(t).map(|()| c.timeout = Some(t)),
        };
        let set = set.and_then(|()| match c.blocking {
            true => Ok(()),
            false => fd.set_nonblocking(false).map(|()| c.blocking = true),
        });
        if let Err(e) = set {
            tracing::debug!(iface = %self.shared.cfg.iface, "blocking receive unavailable, using ppoll: {e}");
            let _ = fd.set_nonblocking(true);
            *c = Coarse {
                tick: Some(Duration::ZERO),
                ..Coarse::default()
            };
            return false;
        }
        true
    }
}

impl BusRx for SocketCanRx {
    async fn recv(&mut self) -> Result<BusEvent, BusError> {
        loop {
            if let Some(ev) = self.pending.pop_front() {
                return Ok(ev);
            }
            if self.down {
                self.wait_up().await?;
            } else {
                self.read_one().await?;
            }
        }
    }

    fn stats(&self) -> BusStats {
        self.shared.stats()
    }

    fn blocking(&mut self) -> Option<&mut dyn BlockingRx> {
        Some(self)
    }
}

/// Waiting on the calling thread: one `recvmmsg` of everything queued (up to [`sys::BATCH`]
/// datagrams) that blocks for the first while its `SO_RCVTIMEO` surely ends before the
/// timeout ([`coarse_wait`]), then `ppoll` for the rest of the timeout and a non-blocking
/// `recvmmsg`. No runtime, no other thread: a frame that arrives during the blocking read
/// costs the reader that one call, and a batch shorter than [`sys::BATCH`] says the queue is
/// empty, so the drain after a trigger frame needs no read that fails with `EAGAIN`. The
/// high-water mark counts datagrams read back to back before a read came back short or empty.
impl BlockingRx for SocketCanRx {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        // No clock read for a zero timeout (the drain after each trigger frame).
        let end = (!timeout.is_zero()).then(|| Instant::now().checked_add(timeout));
        loop {
            if let Some(ev) = self.pending.pop_front() {
                return Ok(Some(ev));
            }
            let left = || match end {
                None => Duration::ZERO,
                Some(None) => Duration::MAX,
                Some(Some(e)) => e.saturating_duration_since(Instant::now()),
            };
            if self.down {
                let now = Instant::now();
                let next = match self.next_up_check {
                    Some(t) if now < t => t,
                    _ => {
                        if self.check_up()? {
                            continue;
                        }
                        *self.next_up_check.insert(now + self.shared.cfg.down_poll)
                    }
                };
                let wait = left();
                if wait.is_zero() {
                    return Ok(None);
                }
                std::thread::sleep(wait.min(next.saturating_duration_since(now)));
                continue;
            }
            let Some(fd) = self.fd.clone() else {
                self.go_down(true);
                continue;
            };
            // Seen empty and time left: wait for it, in a read that blocks while its timeout
            // surely ends first, else in ppoll. No time left: one read says what is there.
            let wait = left();
            let mut empty = sys::Empty::Return;
            if self.drained && !wait.is_zero() {
                self.fresh_empty = false;
                if self.block_within(&fd, wait) {
                    empty = sys::Empty::WaitForOne;
                } else {
                    match sys::wait_readable(&fd, wait) {
                        Ok(true) => self.drained = false,
                        Ok(false) => return Ok(None),
                        Err(e) if e.raw_os_error() == Some(libc::EINTR) => continue,
                        Err(e) => return Err(self.shared.io("ppoll", e)),
                    }
                }
            }
            self.fresh_empty = false;
            match sys::recv_batch(&fd, &mut self.batch, empty) {
                // Nothing queued, or nothing within the blocking read's timeout: the rest of
                // the wait (if any) is the next round's.
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    self.drained = true;
                    self.run = 0;
                    if left().is_zero() {
                        return Ok(None);
                    }
                }
                Err(e) => self.took(Err(e))?,
                Ok(n) => {
                    for i in 0..n {
                        match self.batch.frame(i) {
                            Some(frame) => {
                                let t_ns = self.batch.t_ns[i]
                                    .unwrap_or_else(|| unix_ns(SystemTime::now()));
                                self.on_frame_at(frame, t_ns);
                            }
                            None => Counters::bump(&self.shared.counters.rx_malformed),
                        }
                    }
                    self.run += n as u64;
                    self.high_water = self.high_water.max(self.run);
                    if n < sys::BATCH {
                        self.drained = true;
                        self.fresh_empty = true;
                        self.run = 0;
                    }
                }
            }
        }
    }

    /// The rest of what the last read brought; no system call when that read came back
    /// short (the queue was empty then), so the drain after a trigger frame costs none.
    fn recv_queued(&mut self) -> Result<Option<BusEvent>, BusError> {
        if self.pending.is_empty() && self.drained && std::mem::take(&mut self.fresh_empty) {
            return Ok(None);
        }
        self.recv_timeout(Duration::ZERO)
    }

    fn queue_high_water(&self) -> u64 {
        self.high_water
    }
}
