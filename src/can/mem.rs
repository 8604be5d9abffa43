//! An in-memory CAN bus for fast, deterministic tests: N nodes on one broadcast medium.
//!
//! Semantics follow SocketCAN on one interface: a frame sent by one node is delivered to every
//! other node whose [`RxFilter`] accepts it (a node sees its own frames only with
//! [`NodeConfig::recv_own`]), each receiver has a bounded queue (overflow drops the frame and
//! counts `rx_dropped`, like a full socket receive buffer), and every receiver gets the same
//! timestamp, taken from the bus's [`Clock`] at send time.
//!
//! Faults for tests: [`MemBus::set_down`] takes the whole medium down and up (state events to
//! every node, sends dropped meanwhile); [`MemControl`] injects events into one node and makes
//! its sends fail.

use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use super::bus::{
    BlockingRx, Bus, BusError, BusEvent, BusRx, BusState, BusStats, BusTx, Counters, DropReason,
    RxFilter, SendOutcome,
};
use super::frame::{Frame, Received};
use super::mem_queue::{self, Delivered, Empty, QueueRx, QueueTx};

/// Where the in-memory bus takes its timestamps from.
pub trait Clock: Send + Sync + 'static {
    /// Now, ns since the Unix epoch (or any epoch the test chooses).
    fn now_ns(&self) -> u64;
}

/// The system's real-time clock (`CLOCK_REALTIME`), as SocketCAN's kernel timestamps.
#[derive(Clone, Copy, Debug, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now_ns(&self) -> u64 {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0)
    }
}

/// A clock the test sets by hand; clones share the same time.
#[derive(Clone, Debug, Default)]
pub struct ManualClock(Arc<AtomicU64>);

impl ManualClock {
    /// A clock reading `t_ns`.
    pub fn new(t_ns: u64) -> Self {
        ManualClock(Arc::new(AtomicU64::new(t_ns)))
    }
    /// Sets the time.
    pub fn set_ns(&self, t_ns: u64) {
        self.0.store(t_ns, Ordering::SeqCst);
    }
    /// Moves the time forward by `dt_ns`.
    pub fn advance_ns(&self, dt_ns: u64) {
        self.0.fetch_add(dt_ns, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.0.load(Ordering::SeqCst)
    }
}

/// How one node attaches to the medium.
#[derive(Clone, Debug)]
pub struct NodeConfig {
    /// Which frames it receives.
    pub filter: RxFilter,
    /// Receive its own frames too (`CAN_RAW_RECV_OWN_MSGS`).
    pub recv_own: bool,
    /// Receive queue length in events; a full queue drops (and counts) new frames.
    pub queue_len: usize,
}

impl Default for NodeConfig {
    fn default() -> Self {
        NodeConfig {
            filter: RxFilter::All,
            recv_own: false,
            queue_len: 1024,
        }
    }
}

/// A send failure to simulate on one node (see [`MemControl::set_tx_fault`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TxFault {
    /// Every send returns `Dropped(QueueFull)`, as on `ENOBUFS`.
    QueueFull,
    /// Every send returns `Dropped(Down)`.
    Down,
    /// Every send returns `Err(BusError::Injected)`.
    Fail,
}

impl TxFault {
    fn to_u8(f: Option<TxFault>) -> u8 {
        match f {
            None => 0,
            Some(TxFault::QueueFull) => 1,
            Some(TxFault::Down) => 2,
            Some(TxFault::Fail) => 3,
        }
    }
    fn from_u8(v: u8) -> Option<TxFault> {
        match v {
            1 => Some(TxFault::QueueFull),
            2 => Some(TxFault::Down),
            3 => Some(TxFault::Fail),
            _ => None,
        }
    }
}

struct Slot {
    node: usize,
    filter: RxFilter,
    recv_own: bool,
    queue: QueueTx,
    counters: Arc<Counters>,
}

struct Nodes {
    slots: Vec<Slot>,
    next: usize,
    down: bool,
}

struct Medium {
    clock: Box<dyn Clock>,
    nodes: Mutex<Nodes>,
}

impl Medium {
    fn lock(&self) -> MutexGuard<'_, Nodes> {
        // A panic elsewhere while holding the lock leaves the node list consistent (every
        // mutation is a single push/retain), so a poisoned lock is still usable.
        self.nodes.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// Queues `ev` for one slot; a full queue counts a receive drop. False if the node is gone.
fn deliver(slot: &Slot, ev: BusEvent) -> bool {
    match slot.queue.deliver(ev) {
        Delivered::Queued => true,
        Delivered::Full => {
            Counters::bump(&slot.counters.rx_dropped);
            true
        }
        Delivered::Gone => false,
    }
}

/// The medium; clones are handles to the same bus.
#[derive(Clone)]
pub struct MemBus {
    medium: Arc<Medium>,
}

impl Default for MemBus {
    fn default() -> Self {
        Self::new()
    }
}

impl MemBus {
    /// A bus timestamping with the system clock.
    pub fn new() -> Self {
        Self::with_clock(SystemClock)
    }

    /// A bus timestamping with `clock` (e.g. a [`ManualClock`] the test drives).
    pub fn with_clock(clock: impl Clock) -> Self {
        MemBus {
            medium: Arc::new(Medium {
                clock: Box::new(clock),
                nodes: Mutex::new(Nodes {
                    slots: Vec::new(),
                    next: 0,
                    down: false,
                }),
            }),
        }
    }

    /// Attaches a new node.
    pub fn node(&self, cfg: NodeConfig) -> MemNode {
        let (queue, rx) = mem_queue::queue(cfg.queue_len);
        let counters = Arc::new(Counters::default());
        let mut nodes = self.medium.lock();
        let node = nodes.next;
        nodes.next += 1;
        nodes.slots.push(Slot {
            node,
            filter: cfg.filter,
            recv_own: cfg.recv_own,
            queue,
            counters: counters.clone(),
        });
        let fault = Arc::new(AtomicU8::new(0));
        MemNode {
            tx: MemTx {
                medium: self.medium.clone(),
                node,
                counters: counters.clone(),
                fault: fault.clone(),
            },
            rx: MemRx {
                queue: rx,
                counters,
            },
            control: MemControl {
                medium: self.medium.clone(),
                node,
                fault,
            },
        }
    }

    /// Takes the whole medium down (`true`) or back up. Every node gets `State(Down)`, then
    /// `State(Active)` on the way back; sends in between are dropped as `Down`.
    pub fn set_down(&self, down: bool) {
        let mut nodes = self.medium.lock();
        if nodes.down == down {
            return;
        }
        nodes.down = down;
        let state = if down {
            BusState::Down
        } else {
            BusState::Active
        };
        nodes.slots.retain(|s| {
            if !down {
                Counters::bump(&s.counters.down_events);
            }
            deliver(s, BusEvent::State(state))
        });
    }

    /// Nodes currently attached (a node leaves when its receiver is dropped and a frame or
    /// event finds it gone).
    pub fn node_count(&self) -> usize {
        self.medium.lock().slots.len()
    }
}

/// One node before splitting. Implements [`Bus`].
pub struct MemNode {
    tx: MemTx,
    rx: MemRx,
    control: MemControl,
}

impl MemNode {
    /// A handle to inject faults into this node (take it before [`Bus::split`]).
    pub fn control(&self) -> MemControl {
        self.control.clone()
    }
}

impl Bus for MemNode {
    type Tx = MemTx;
    type Rx = MemRx;
    fn split(self) -> (MemTx, MemRx) {
        (self.tx, self.rx)
    }
}

/// Sending half of a [`MemNode`].
#[derive(Clone)]
pub struct MemTx {
    medium: Arc<Medium>,
    node: usize,
    counters: Arc<Counters>,
    fault: Arc<AtomicU8>,
}

impl BusTx for MemTx {
    fn try_send(&self, frame: &Frame) -> Result<SendOutcome, BusError> {
        let outcome = match TxFault::from_u8(self.fault.load(Ordering::Relaxed)) {
            Some(TxFault::Fail) => return Err(BusError::Injected),
            Some(TxFault::QueueFull) => SendOutcome::Dropped(DropReason::QueueFull),
            Some(TxFault::Down) => SendOutcome::Dropped(DropReason::Down),
            None => {
                let mut nodes = self.medium.lock();
                if nodes.down {
                    SendOutcome::Dropped(DropReason::Down)
                } else {
                    let t_ns = self.medium.clock.now_ns();
                    let ev = BusEvent::Frame(Received {
                        frame: *frame,
                        t_ns,
                    });
                    let me = self.node;
                    nodes.slots.retain(|s| {
                        if (s.node == me && !s.recv_own) || !s.filter.accepts(frame) {
                            return true;
                        }
                        deliver(s, ev)
                    });
                    SendOutcome::Sent
                }
            }
        };
        Ok(self.counters.count_send(outcome))
    }

    fn stats(&self) -> BusStats {
        self.counters.snapshot()
    }
}

/// Receiving half of a [`MemNode`]: awaited ([`BusRx`]) or waited for on the calling thread
/// ([`BlockingRx`]).
pub struct MemRx {
    queue: QueueRx,
    counters: Arc<Counters>,
}

impl MemRx {
    /// The next event if one is queued, without waiting (for tests driven step by step).
    pub fn try_recv(&mut self) -> Option<BusEvent> {
        let ev = self.queue.try_pop().ok()?;
        self.count(&ev);
        Some(ev)
    }

    fn count(&self, ev: &BusEvent) {
        match ev {
            BusEvent::Frame(_) => Counters::bump(&self.counters.received),
            BusEvent::Error(_) => Counters::bump(&self.counters.error_frames),
            _ => {}
        }
    }
}

impl BusRx for MemRx {
    async fn recv(&mut self) -> Result<BusEvent, BusError> {
        let ev = self.queue.pop().await.map_err(|_| BusError::Closed)?;
        self.count(&ev);
        Ok(ev)
    }

    fn stats(&self) -> BusStats {
        self.counters.snapshot()
    }

    fn blocking(&mut self) -> Option<&mut dyn BlockingRx> {
        Some(self)
    }
}

impl BlockingRx for MemRx {
    fn recv_timeout(&mut self, timeout: std::time::Duration) -> Result<Option<BusEvent>, BusError> {
        match self.queue.pop_timeout(timeout) {
            Ok(ev) => {
                self.count(&ev);
                Ok(Some(ev))
            }
            Err(Empty::Timeout) => Ok(None),
            Err(Empty::Closed) => Err(BusError::Closed),
        }
    }

    /// The longest the queue got (exact: measured at each delivery).
    fn queue_high_water(&self) -> u64 {
        self.queue.high_water()
    }
}

/// Fault injection for one node.
#[derive(Clone)]
pub struct MemControl {
    medium: Arc<Medium>,
    node: usize,
    fault: Arc<AtomicU8>,
}

impl MemControl {
    /// Queues `ev` (a state change, an error report, a frame) for this node's receiver.
    /// Returns false when the node is gone.
    pub fn inject(&self, ev: BusEvent) -> bool {
        let nodes = self.medium.lock();
        nodes
            .slots
            .iter()
            .find(|s| s.node == self.node)
            .is_some_and(|s| deliver(s, ev))
    }

    /// Makes every following send of this node fail as `fault`, or work again with `None`.
    pub fn set_tx_fault(&self, fault: Option<TxFault>) {
        self.fault.store(TxFault::to_u8(fault), Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::bus::{ErrorReport, FrameId};

    fn f(id: u32, d: &[u8]) -> Frame {
        Frame::standard(id, d).unwrap()
    }

    fn frame_of(ev: Option<BusEvent>) -> Received {
        match ev {
            Some(BusEvent::Frame(r)) => r,
            other => panic!("expected a frame, got {other:?}"),
        }
    }

    #[test]
    fn broadcast_reaches_others_not_self() {
        let clock = ManualClock::new(1_000);
        let bus = MemBus::with_clock(clock.clone());
        let (a_tx, mut a_rx) = bus.node(NodeConfig::default()).split();
        let (_b_tx, mut b_rx) = bus.node(NodeConfig::default()).split();
        let (_c_tx, mut c_rx) = bus.node(NodeConfig::default()).split();
        clock.advance_ns(500);
        assert_eq!(a_tx.try_send(&f(0x10, &[1, 2])).unwrap(), SendOutcome::Sent);
        for rx in [&mut b_rx, &mut c_rx] {
            let r = frame_of(rx.try_recv());
            assert_eq!(r.frame, f(0x10, &[1, 2]));
            assert_eq!(r.t_ns, 1_500);
            assert!(rx.try_recv().is_none());
        }
        assert!(
            a_rx.try_recv().is_none(),
            "own frames not echoed by default"
        );
        assert_eq!(a_tx.stats().sent, 1);
        assert_eq!(b_rx.stats().received, 1);
    }

    #[test]
    fn recv_own_and_filters() {
        let bus = MemBus::new();
        let (a_tx, mut a_rx) = bus
            .node(NodeConfig {
                recv_own: true,
                ..NodeConfig::default()
            })
            .split();
        let (_b_tx, mut b_rx) = bus
            .node(NodeConfig {
                filter: RxFilter::Ids(vec![FrameId::standard(0x20)]),
                ..NodeConfig::default()
            })
            .split();
        a_tx.try_send(&f(0x10, &[])).unwrap();
        a_tx.try_send(&f(0x20, &[9])).unwrap();
        assert_eq!(frame_of(a_rx.try_recv()).frame.id(), 0x10);
        assert_eq!(frame_of(a_rx.try_recv()).frame.id(), 0x20);
        assert_eq!(frame_of(b_rx.try_recv()).frame.id(), 0x20);
        assert!(b_rx.try_recv().is_none());
    }

    #[test]
    fn full_receive_queue_drops_and_counts() {
        let bus = MemBus::new();
        let (a_tx, _a_rx) = bus.node(NodeConfig::default()).split();
        let (_b_tx, mut b_rx) = bus
            .node(NodeConfig {
                queue_len: 2,
                ..NodeConfig::default()
            })
            .split();
        for i in 0..5 {
            assert_eq!(a_tx.try_send(&f(1, &[i])).unwrap(), SendOutcome::Sent);
        }
        assert_eq!(frame_of(b_rx.try_recv()).frame.data(), &[0]);
        assert_eq!(frame_of(b_rx.try_recv()).frame.data(), &[1]);
        assert!(b_rx.try_recv().is_none());
        assert_eq!(b_rx.stats().rx_dropped, 3);
    }

    #[test]
    fn down_and_up_are_events_and_sends_are_dropped() {
        let bus = MemBus::new();
        let (a_tx, mut a_rx) = bus.node(NodeConfig::default()).split();
        let (_b_tx, mut b_rx) = bus.node(NodeConfig::default()).split();
        bus.set_down(true);
        assert_eq!(a_rx.try_recv(), Some(BusEvent::State(BusState::Down)));
        assert_eq!(
            a_tx.try_send(&f(1, &[])).unwrap(),
            SendOutcome::Dropped(DropReason::Down)
        );
        assert_eq!(b_rx.try_recv(), Some(BusEvent::State(BusState::Down)));
        assert!(b_rx.try_recv().is_none(), "nothing delivered while down");
        bus.set_down(false);
        assert_eq!(b_rx.try_recv(), Some(BusEvent::State(BusState::Active)));
        a_tx.try_send(&f(1, &[])).unwrap();
        frame_of(b_rx.try_recv());
        let s = a_tx.stats();
        assert_eq!((s.sent, s.dropped_down, s.down_events), (1, 1, 1));
    }

    #[test]
    fn injected_faults() {
        let bus = MemBus::new();
        let node = bus.node(NodeConfig::default());
        let ctl = node.control();
        let (tx, mut rx) = node.split();
        ctl.set_tx_fault(Some(TxFault::QueueFull));
        assert_eq!(
            tx.try_send(&f(1, &[])).unwrap(),
            SendOutcome::Dropped(DropReason::QueueFull)
        );
        ctl.set_tx_fault(Some(TxFault::Fail));
        assert!(matches!(tx.try_send(&f(1, &[])), Err(BusError::Injected)));
        ctl.set_tx_fault(None);
        assert_eq!(tx.try_send(&f(1, &[])).unwrap(), SendOutcome::Sent);
        assert_eq!(tx.stats().dropped_enobufs, 1);
        let rep = ErrorReport::decode(0x40, &[], 3);
        assert!(ctl.inject(BusEvent::Error(rep)));
        assert!(ctl.inject(BusEvent::State(BusState::BusOff)));
        assert_eq!(rx.try_recv(), Some(BusEvent::Error(rep)));
        assert_eq!(rx.try_recv(), Some(BusEvent::State(BusState::BusOff)));
        assert_eq!(rx.stats().error_frames, 1);
    }

    #[test]
    fn sender_works_from_a_plain_thread_and_receiver_wakes() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let bus = MemBus::new();
        let (tx, _rx_a) = bus.node(NodeConfig::default()).split();
        let (_tx_b, mut rx) = bus.node(NodeConfig::default()).split();
        let t = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(20));
            tx.try_send(&f(0x33, &[3])).unwrap()
        });
        let ev = rt.block_on(async { rx.recv().await.unwrap() });
        assert_eq!(frame_of(Some(ev)).frame.id(), 0x33);
        assert_eq!(t.join().unwrap(), SendOutcome::Sent);
    }

    #[test]
    fn blocking_receive_times_out_wakes_on_a_send_and_reports_its_high_water() {
        use std::time::{Duration, Instant};
        let bus = MemBus::new();
        let (tx, _rx_a) = bus.node(NodeConfig::default()).split();
        let (_tx_b, mut rx) = bus.node(NodeConfig::default()).split();
        let t = Instant::now();
        assert_eq!(rx.recv_timeout(Duration::from_millis(30)).unwrap(), None);
        assert!(t.elapsed() >= Duration::from_millis(30));
        for i in 0..3 {
            tx.try_send(&f(0x40, &[i])).unwrap();
        }
        assert_eq!(rx.queue_high_water(), 3);
        for i in 0..3 {
            let ev = rx.recv_timeout(Duration::ZERO).unwrap();
            assert_eq!(frame_of(ev).frame.data(), &[i]);
        }
        assert_eq!(rx.recv_timeout(Duration::ZERO).unwrap(), None);
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            tx.try_send(&f(0x33, &[3])).unwrap()
        });
        let ev = rx.recv_timeout(Duration::from_secs(5)).unwrap();
        assert_eq!(frame_of(ev).frame.id(), 0x33);
        t.join().unwrap();
        drop(bus);
        assert_eq!(rx.stats().received, 4);
    }

    #[test]
    fn blocking_receive_says_closed_once_the_bus_is_gone() {
        let bus = MemBus::new();
        let (_tx, mut rx) = bus.node(NodeConfig::default()).split();
        drop(_tx);
        drop(bus);
        assert!(matches!(
            rx.recv_timeout(std::time::Duration::from_secs(1)),
            Err(BusError::Closed)
        ));
    }

    #[test]
    fn dropped_receiver_leaves_the_bus() {
        let bus = MemBus::new();
        let (tx, _rx) = bus.node(NodeConfig::default()).split();
        let (_tx2, rx2) = bus.node(NodeConfig::default()).split();
        assert_eq!(bus.node_count(), 2);
        drop(rx2);
        tx.try_send(&f(1, &[])).unwrap();
        assert_eq!(bus.node_count(), 1);
    }
}
