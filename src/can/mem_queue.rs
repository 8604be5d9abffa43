//! One in-memory node's receive queue: bounded, awaited by [`BusRx::recv`] (tokio) or waited
//! for on the calling thread with a timeout ([`BlockingRx`]).
//!
//! [`BusRx::recv`]: super::bus::BusRx::recv
//! [`BlockingRx`]: super::bus::BlockingRx

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::sync::Notify;

use super::bus::BusEvent;

/// Events queued up front (more only if a test asks for a longer queue and fills it).
const PREALLOCATED: usize = 4096;

struct State {
    events: VecDeque<BusEvent>,
    cap: usize,
    /// The receiving end was dropped: deliveries fail, the node leaves the bus.
    rx_gone: bool,
    /// The sending end (the medium's slot) was dropped: the receiver is told `Closed`.
    tx_gone: bool,
    /// The deepest the queue got, in events.
    high_water: u64,
}

struct Shared {
    state: Mutex<State>,
    /// Wakes a thread waiting in [`QueueRx::pop_timeout`].
    ready: Condvar,
    /// Wakes a task awaiting [`QueueRx::pop`] (a permit is kept if none waits yet).
    notify: Notify,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // Every mutation is a single push, pop or flag store: a poisoned lock is consistent.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// What a delivery did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Delivered {
    Queued,
    /// The queue was full: the event is dropped.
    Full,
    /// The receiver is gone.
    Gone,
}

/// Why a pop found nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Empty {
    /// Nothing came in time.
    Timeout,
    /// The sending end is gone and the queue is empty.
    Closed,
}

/// The medium's end of a queue.
pub(crate) struct QueueTx(Arc<Shared>);

/// The node's end of a queue.
pub(crate) struct QueueRx(Arc<Shared>);

/// A queue of `cap` (at least 1) events.
pub(crate) fn queue(cap: usize) -> (QueueTx, QueueRx) {
    let cap = cap.max(1);
    let shared = Arc::new(Shared {
        state: Mutex::new(State {
            events: VecDeque::with_capacity(cap.min(PREALLOCATED)),
            cap,
            rx_gone: false,
            tx_gone: false,
            high_water: 0,
        }),
        ready: Condvar::new(),
        notify: Notify::new(),
    });
    (QueueTx(shared.clone()), QueueRx(shared))
}

impl QueueTx {
    pub(crate) fn deliver(&self, ev: BusEvent) -> Delivered {
        let mut s = self.0.lock();
        if s.rx_gone {
            return Delivered::Gone;
        }
        if s.events.len() >= s.cap {
            return Delivered::Full;
        }
        s.events.push_back(ev);
        s.high_water = s.high_water.max(s.events.len() as u64);
        drop(s);
        self.0.ready.notify_one();
        self.0.notify.notify_one();
        Delivered::Queued
    }
}

impl Drop for QueueTx {
    fn drop(&mut self) {
        self.0.lock().tx_gone = true;
        self.0.ready.notify_all();
        self.0.notify.notify_one();
    }
}

impl QueueRx {
    /// The next event if one is queued.
    pub(crate) fn try_pop(&self) -> Result<BusEvent, Empty> {
        let mut s = self.0.lock();
        match s.events.pop_front() {
            Some(ev) => Ok(ev),
            None if s.tx_gone => Err(Empty::Closed),
            None => Err(Empty::Timeout),
        }
    }

    /// The next event, waiting on this thread at most `timeout`.
    pub(crate) fn pop_timeout(&self, timeout: Duration) -> Result<BusEvent, Empty> {
        let end = Instant::now().checked_add(timeout);
        let mut s = self.0.lock();
        loop {
            if let Some(ev) = s.events.pop_front() {
                return Ok(ev);
            }
            if s.tx_gone {
                return Err(Empty::Closed);
            }
            let left = match end {
                Some(end) => end.saturating_duration_since(Instant::now()),
                None => Duration::from_secs(3600),
            };
            if left.is_zero() {
                return Err(Empty::Timeout);
            }
            s = self
                .0
                .ready
                .wait_timeout(s, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
    }

    /// The next event, awaited; `Closed` once the sending end is gone and the queue is empty.
    pub(crate) async fn pop(&self) -> Result<BusEvent, Empty> {
        loop {
            // Taken before looking, so a delivery in between leaves a permit: no lost wake-up.
            let notified = self.0.notify.notified();
            match self.try_pop() {
                Err(Empty::Timeout) => notified.await,
                other => return other,
            }
        }
    }

    /// The deepest the queue got, in events.
    pub(crate) fn high_water(&self) -> u64 {
        self.0.lock().high_water
    }
}

impl Drop for QueueRx {
    fn drop(&mut self) {
        self.0.lock().rx_gone = true;
    }
}
