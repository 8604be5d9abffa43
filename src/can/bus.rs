//! The transport abstraction shared by the daemon and the plant emulator.
//!
//! A bus node is opened as one value implementing [`Bus`] and then [`split`](Bus::split) into:
//!
//! - a sender, [`BusTx`]: `Clone + Send + Sync`, a plain non-blocking call usable from the
//!   daemon's dedicated (non-async) control thread. A full transmit queue never blocks or
//!   spins: the frame is dropped, counted, and the caller told ([`SendOutcome::Dropped`]),
//!   because a control loop must rather send the next period's fresh command than a stale one
//!   late.
//! - a receiver, [`BusRx`]: async (tokio), yielding [`BusEvent`]s: frames with their receive
//!   timestamps, and changes of the bus state (error counters, bus-off, interface down).
//!
//! Both halves share one socket (one node on the bus), so a node does not receive the frames
//! it sent itself, as SocketCAN with `CAN_RAW_RECV_OWN_MSGS` off.
//!
//! Implementations: [`super::socketcan`] (Linux SocketCAN) and [`super::mem`] (in-memory, for
//! tests).

use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};

use super::frame::{Frame, Received};

/// The state of the bus as seen by this node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BusState {
    /// Error-active: normal operation.
    Active,
    /// An error counter passed the warning level (96).
    ErrorWarning,
    /// An error counter passed the error-passive level (128): the controller may still send
    /// but can no longer signal errors actively.
    ErrorPassive,
    /// The controller left the bus (transmit error counter above 255); nothing is sent until
    /// it restarts.
    BusOff,
    /// The network interface is down or gone; the transport retries until it is back.
    Down,
}

/// One error frame as reported by the CAN controller driver (`linux/can/error.h`), decoded.
///
/// Error frames are not bus traffic: they are the driver telling about the controller. The
/// state changes they carry are also delivered as [`BusEvent::State`] / [`BusEvent::Restarted`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ErrorReport {
    /// Receive time, ns since the Unix epoch (kernel timestamp on SocketCAN).
    pub t_ns: u64,
    /// Error classes: the `CAN_ERR_*` bits of the error frame's identifier.
    pub classes: u32,
    /// Controller status bits (`CAN_ERR_CRTL_*`, data byte 1).
    pub controller: u8,
    /// Protocol violation type and location (`CAN_ERR_PROT_*`, data bytes 2 and 3).
    pub protocol: [u8; 2],
    /// Transceiver status (`CAN_ERR_TRX_*`, data byte 4).
    pub transceiver: u8,
    /// Transmit and receive error counters (data bytes 6 and 7), when the driver sent them
    /// (`CAN_ERR_CNT`).
    pub counters: Option<(u8, u8)>,
}

/// Error classes (`can_id` bits of an error frame, `linux/can/error.h`).
pub mod err_class {
    /// TX timeout (by netdevice driver).
    pub const TX_TIMEOUT: u32 = 0x0001;
    /// Lost arbitration (data byte 0: bit number).
    pub const LOSTARB: u32 = 0x0002;
    /// Controller problems (data byte 1).
    pub const CRTL: u32 = 0x0004;
    /// Protocol violations (data bytes 2, 3).
    pub const PROT: u32 = 0x0008;
    /// Transceiver status (data byte 4).
    pub const TRX: u32 = 0x0010;
    /// Received no ACK on transmission.
    pub const ACK: u32 = 0x0020;
    /// Bus off.
    pub const BUSOFF: u32 = 0x0040;
    /// Bus error (may flood!).
    pub const BUSERROR: u32 = 0x0080;
    /// Controller restarted.
    pub const RESTARTED: u32 = 0x0100;
    /// TX/RX error counters in data bytes 6 and 7.
    pub const CNT: u32 = 0x0200;
    /// The classes a control node wants by default: everything that says the bus is degraded
    /// or gone, without the per-frame floods (lost arbitration is normal on a busy bus, bus
    /// errors may come once per bad frame).
    pub const DEFAULT_MASK: u32 = TX_TIMEOUT | CRTL | PROT | TRX | ACK | BUSOFF | RESTARTED | CNT;
}

/// Controller status bits (data byte 1 of a `CAN_ERR_CRTL` error frame).
pub mod err_crtl {
    /// Receive buffer overflow.
    pub const RX_OVERFLOW: u8 = 0x01;
    /// Transmit buffer overflow.
    pub const TX_OVERFLOW: u8 = 0x02;
    /// Reached warning level for RX errors.
    pub const RX_WARNING: u8 = 0x04;
    /// Reached warning level for TX errors.
    pub const TX_WARNING: u8 = 0x08;
    /// Reached error-passive status RX.
    pub const RX_PASSIVE: u8 = 0x10;
    /// Reached error-passive status TX.
    pub const TX_PASSIVE: u8 = 0x20;
    /// Recovered to error-active state.
    pub const ACTIVE: u8 = 0x40;
}

impl ErrorReport {
    /// Decodes an error frame from its identifier (with or without `CAN_ERR_FLAG`) and its
    /// (up to 8) data bytes; missing bytes read as zero.
    pub fn decode(can_id: u32, data: &[u8], t_ns: u64) -> Self {
        let b = |i: usize| data.get(i).copied().unwrap_or(0);
        let classes = can_id & 0x1FFF_FFFF;
        ErrorReport {
            t_ns,
            classes,
            controller: b(1),
            protocol: [b(2), b(3)],
            transceiver: b(4),
            counters: (classes & err_class::CNT != 0).then(|| (b(6), b(7))),
        }
    }

    /// The bus state this report announces, if any. Bus-off wins over the controller bits; a
    /// restart means error-active again.
    pub fn state(&self) -> Option<BusState> {
        use err_crtl::*;
        if self.classes & err_class::BUSOFF != 0 {
            return Some(BusState::BusOff);
        }
        if self.classes & err_class::CRTL != 0 {
            let c = self.controller;
            if c & (TX_PASSIVE | RX_PASSIVE) != 0 {
                return Some(BusState::ErrorPassive);
            }
            if c & (TX_WARNING | RX_WARNING) != 0 {
                return Some(BusState::ErrorWarning);
            }
            if c & ACTIVE != 0 {
                return Some(BusState::Active);
            }
        }
        if self.restarted() {
            return Some(BusState::Active);
        }
        None
    }

    /// True when the controller reports it restarted after bus-off.
    pub fn restarted(&self) -> bool {
        self.classes & err_class::RESTARTED != 0
    }
}

impl std::fmt::Display for ErrorReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use err_class::*;
        const NAMES: [(u32, &str); 10] = [
            (TX_TIMEOUT, "tx-timeout"),
            (LOSTARB, "lost-arbitration"),
            (CRTL, "controller"),
            (PROT, "protocol-violation"),
            (TRX, "transceiver"),
            (ACK, "no-ack"),
            (BUSOFF, "bus-off"),
            (BUSERROR, "bus-error"),
            (RESTARTED, "restarted"),
            (CNT, "counters"),
        ];
        write!(f, "CAN error frame:")?;
        for (bit, name) in NAMES {
            if self.classes & bit != 0 {
                write!(f, " {name}")?;
            }
        }
        if self.classes & CRTL != 0 {
            write!(f, " (controller {:#04x})", self.controller)?;
        }
        if let Some((tx, rx)) = self.counters {
            write!(f, " tec={tx} rec={rx}")?;
        }
        Ok(())
    }
}

/// What a receiver yields.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusEvent {
    /// A frame from another node, with its receive timestamp.
    Frame(Received),
    /// The bus state changed (only changes are reported).
    State(BusState),
    /// The controller restarted after bus-off (also followed by `State(Active)`).
    Restarted,
    /// An error frame from the controller driver (state changes in it are reported as well).
    Error(ErrorReport),
}

/// Why a frame was not sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// The transmit queue is full (`ENOBUFS` / `EAGAIN` on SocketCAN).
    QueueFull,
    /// The interface is down or gone (`ENETDOWN`, `ENXIO`, `ENODEV`).
    Down,
}

/// The result of a non-blocking send.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SendOutcome {
    /// Handed to the kernel (or the in-memory medium).
    Sent,
    /// Not sent; counted in [`BusStats`]. Never retried by the transport.
    Dropped(DropReason),
}

/// Counters of one bus node, since it was opened (both halves count into the same set).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Frames sent.
    pub sent: u64,
    /// Frames dropped on send because the transmit queue was full (`ENOBUFS`/`EAGAIN`).
    pub dropped_enobufs: u64,
    /// Frames dropped on send because the interface was down.
    pub dropped_down: u64,
    /// Frames received (error frames not included).
    pub received: u64,
    /// Error frames received.
    pub error_frames: u64,
    /// Frames lost before this node could read them: the kernel's socket receive-queue drop
    /// count (`SO_MEMINFO`, read when the stats are taken), or the in-memory queue's overflow.
    pub rx_dropped: u64,
    /// Received frames that could not be represented (malformed length) and were skipped.
    pub rx_malformed: u64,
    /// Times the interface went down (or disappeared) and was seen again.
    pub down_events: u64,
}

/// Why a bus operation failed (as opposed to a frame being dropped, which is not an error).
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The named interface does not exist.
    #[error("CAN interface {iface:?} does not exist")]
    NoSuchInterface {
        /// Interface name as given.
        iface: String,
    },
    /// A system call failed in a way the transport cannot recover from.
    #[error("CAN interface {iface:?}: {op} failed: {source}")]
    Io {
        /// Interface name.
        iface: String,
        /// What was being done ("open", "send", "recv", ...).
        op: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// A receive filter list the kernel cannot take.
    #[error("CAN interface {iface:?}: {n} receive filters given, at most {max} allowed")]
    TooManyFilters {
        /// Interface name.
        iface: String,
        /// Filters given.
        n: usize,
        /// The kernel's limit (`CAN_RAW_FILTER_MAX`).
        max: usize,
    },
    /// A simulated failure on the in-memory bus.
    #[error("in-memory bus: injected send failure")]
    Injected,
    /// The in-memory medium is gone (every other handle dropped).
    #[error("in-memory bus closed")]
    Closed,
}

/// One identifier a node wants to receive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct FrameId {
    /// 11- or 29-bit identifier.
    pub id: u32,
    /// True for a 29-bit identifier.
    pub extended: bool,
}

impl FrameId {
    /// An 11-bit identifier.
    pub fn standard(id: u32) -> Self {
        FrameId {
            id,
            extended: false,
        }
    }
    /// A 29-bit identifier.
    pub fn extended(id: u32) -> Self {
        FrameId { id, extended: true }
    }
    /// The identifier of a frame.
    pub fn of(frame: &Frame) -> Self {
        FrameId {
            id: frame.id(),
            extended: frame.is_extended(),
        }
    }
}

/// Which frames a node receives. On SocketCAN this becomes the kernel's `CAN_RAW_FILTER`, so
/// foreign traffic never wakes the process.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum RxFilter {
    /// Every frame (data, remote and FD) on the bus.
    #[default]
    All,
    /// Only frames with one of these identifiers (any kind: data, remote or FD).
    Ids(Vec<FrameId>),
}

impl RxFilter {
    /// True when the filter lets `frame` through.
    pub fn accepts(&self, frame: &Frame) -> bool {
        match self {
            RxFilter::All => true,
            RxFilter::Ids(ids) => ids.contains(&FrameId::of(frame)),
        }
    }
}

/// The sending half: non-blocking, callable from any thread.
pub trait BusTx: Clone + Send + Sync + 'static {
    /// Sends one frame without blocking. A full queue or a down interface drops the frame
    /// (`Ok(Dropped(..))`, counted); `Err` is reserved for failures that retrying cannot fix
    /// (e.g. an FD frame on a classic-only interface).
    fn try_send(&self, frame: &Frame) -> Result<SendOutcome, BusError>;
    /// The node's counters.
    fn stats(&self) -> BusStats;
}

/// The receiving half (async, tokio).
pub trait BusRx: Send + 'static {
    /// The next event. Interface down/up and controller errors are events, not errors; `Err`
    /// means the transport cannot go on. Cancel-safe: dropping the future (e.g. in
    /// `tokio::select!`) loses no event.
    fn recv(&mut self) -> impl Future<Output = Result<BusEvent, BusError>> + Send;
    /// The node's counters.
    fn stats(&self) -> BusStats;
    /// This receiver as one that can also wait on the calling thread, with no async runtime
    /// (`None`, the default: it can only be awaited). The frame-triggered daemon loop
    /// receives through it on its own thread, so a frame reaches the controller with one
    /// wake-up instead of a hop between threads.
    fn blocking(&mut self) -> Option<&mut dyn BlockingRx> {
        None
    }
}

/// A receiver that waits on the calling thread (see [`BusRx::blocking`]). Same events,
/// errors and counters as its [`BusRx::recv`]; the two may be mixed on one receiver.
pub trait BlockingRx {
    /// The next event, waiting at most `timeout` for it; `Ok(None)` when none came in time
    /// (`Duration::ZERO`: only what is queued now). `Err` as for [`BusRx::recv`].
    fn recv_timeout(&mut self, timeout: std::time::Duration) -> Result<Option<BusEvent>, BusError>;
    /// The next event of what the last read brought, or else of what is queued now; a
    /// receiver that reads in batches may answer `Ok(None)` without looking again when its
    /// last read found the queue empty (an event that arrived since comes with the next
    /// [`Self::recv_timeout`]). For draining what one wake-up brought. The default:
    /// `recv_timeout(Duration::ZERO)`.
    fn recv_queued(&mut self) -> Result<Option<BusEvent>, BusError> {
        self.recv_timeout(std::time::Duration::ZERO)
    }
    /// The most frames this receiver found queued at once since it was opened (frames read
    /// back to back before its queue was empty): how deep the queue between the transport and
    /// its reader got, in frames.
    fn queue_high_water(&self) -> u64;
}

/// A node on a bus, before it is split into its two halves.
pub trait Bus: Send + 'static {
    /// The sending half.
    type Tx: BusTx;
    /// The receiving half.
    type Rx: BusRx;
    /// Splits the node; both halves keep counting into the same [`BusStats`].
    fn split(self) -> (Self::Tx, Self::Rx);
}

/// Shared atomic counters behind [`BusStats`].
#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub sent: AtomicU64,
    pub dropped_enobufs: AtomicU64,
    pub dropped_down: AtomicU64,
    pub received: AtomicU64,
    pub error_frames: AtomicU64,
    pub rx_dropped: AtomicU64,
    pub rx_malformed: AtomicU64,
    pub down_events: AtomicU64,
}

impl Counters {
    pub(crate) fn bump(c: &AtomicU64) {
        c.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a send outcome.
    pub(crate) fn count_send(&self, outcome: SendOutcome) -> SendOutcome {
        Self::bump(match outcome {
            SendOutcome::Sent => &self.sent,
            SendOutcome::Dropped(DropReason::QueueFull) => &self.dropped_enobufs,
            SendOutcome::Dropped(DropReason::Down) => &self.dropped_down,
        });
        outcome
    }

    pub(crate) fn snapshot(&self) -> BusStats {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        BusStats {
            sent: g(&self.sent),
            dropped_enobufs: g(&self.dropped_enobufs),
            dropped_down: g(&self.dropped_down),
            received: g(&self.received),
            error_frames: g(&self.error_frames),
            rx_dropped: g(&self.rx_dropped),
            rx_malformed: g(&self.rx_malformed),
            down_events: g(&self.down_events),
        }
    }
}

/// Turns one error report into the events it implies, given the last reported state; returns
/// the new state. The report itself comes first, then `Restarted`, then a state change.
pub(crate) fn error_events(
    report: ErrorReport,
    state: BusState,
    out: &mut std::collections::VecDeque<BusEvent>,
) -> BusState {
    out.push_back(BusEvent::Error(report));
    if report.restarted() {
        out.push_back(BusEvent::Restarted);
    }
    match report.state() {
        Some(s) if s != state => {
            out.push_back(BusEvent::State(s));
            s
        }
        _ => state,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    // Error frames as linux/can/error.h defines them and drivers (e.g. can_bus_off(),
    // can_change_state() in drivers/net/can/dev) send them.
    #[test]
    fn error_frames_decode_to_states() {
        let busoff = ErrorReport::decode(0x2000_0040, &[0; 8], 7);
        assert_eq!(busoff.state(), Some(BusState::BusOff));
        assert_eq!(busoff.t_ns, 7);
        let warn = ErrorReport::decode(
            err_class::CRTL,
            &[0, err_crtl::TX_WARNING, 0, 0, 0, 0, 97, 0],
            0,
        );
        assert_eq!(warn.state(), Some(BusState::ErrorWarning));
        assert_eq!(warn.counters, None, "counters only with CAN_ERR_CNT");
        let passive = ErrorReport::decode(
            err_class::CRTL | err_class::CNT,
            &[
                0,
                err_crtl::RX_PASSIVE | err_crtl::TX_WARNING,
                0,
                0,
                0,
                0,
                100,
                130,
            ],
            0,
        );
        assert_eq!(passive.state(), Some(BusState::ErrorPassive));
        assert_eq!(passive.counters, Some((100, 130)));
        let active = ErrorReport::decode(err_class::CRTL, &[0, err_crtl::ACTIVE], 0);
        assert_eq!(active.state(), Some(BusState::Active));
        let overflow = ErrorReport::decode(err_class::CRTL, &[0, err_crtl::RX_OVERFLOW], 0);
        assert_eq!(overflow.state(), None);
        let ack = ErrorReport::decode(err_class::ACK, &[], 0);
        assert_eq!(ack.state(), None);
        assert!(ack.to_string().contains("no-ack"));
        let restarted = ErrorReport::decode(err_class::RESTARTED, &[], 0);
        assert!(restarted.restarted());
        assert_eq!(restarted.state(), Some(BusState::Active));
    }

    #[test]
    fn error_events_report_only_changes() {
        let mut q = VecDeque::new();
        let off = ErrorReport::decode(err_class::BUSOFF, &[], 1);
        let s = error_events(off, BusState::Active, &mut q);
        assert_eq!(s, BusState::BusOff);
        assert_eq!(
            q.drain(..).collect::<Vec<_>>(),
            vec![BusEvent::Error(off), BusEvent::State(BusState::BusOff)]
        );
        let s = error_events(off, s, &mut q);
        assert_eq!(q.len(), 1, "same state again: only the report");
        q.clear();
        let rs = ErrorReport::decode(err_class::RESTARTED, &[], 2);
        let s = error_events(rs, s, &mut q);
        assert_eq!(s, BusState::Active);
        assert_eq!(
            q.drain(..).collect::<Vec<_>>(),
            vec![
                BusEvent::Error(rs),
                BusEvent::Restarted,
                BusEvent::State(BusState::Active)
            ]
        );
    }

    #[test]
    fn filters_match_id_and_format() {
        let f = RxFilter::Ids(vec![FrameId::standard(0x100), FrameId::extended(0x100)]);
        assert!(f.accepts(&Frame::standard(0x100, &[1]).unwrap()));
        assert!(f.accepts(&Frame::new(0x100, true, &[1]).unwrap()));
        assert!(f.accepts(&Frame::remote(0x100, false, 2).unwrap()));
        assert!(!f.accepts(&Frame::standard(0x101, &[]).unwrap()));
        let g = RxFilter::Ids(vec![FrameId::standard(0x100)]);
        assert!(!g.accepts(&Frame::new(0x100, true, &[]).unwrap()));
        assert!(RxFilter::All.accepts(&Frame::standard(0x7FF, &[]).unwrap()));
    }

    #[test]
    fn counters_count_outcomes() {
        let c = Counters::default();
        c.count_send(SendOutcome::Sent);
        c.count_send(SendOutcome::Sent);
        c.count_send(SendOutcome::Dropped(DropReason::QueueFull));
        c.count_send(SendOutcome::Dropped(DropReason::Down));
        let s = c.snapshot();
        assert_eq!((s.sent, s.dropped_enobufs, s.dropped_down), (2, 1, 1));
    }
}
