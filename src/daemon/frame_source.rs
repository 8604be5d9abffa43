//! Where the control thread takes its frames from.
//!
//! - [`FrameSource::Channel`]: the receive thread's bounded channel ([`super::rx_task`]). Timer
//!   mode always, and frame mode over a receiver that can only be awaited.
//! - [`FrameSource::Inline`]: frame mode over a receiver that can wait on the calling thread
//!   ([`BlockingRx`]: SocketCAN, the in-memory bus). The control thread blocks on the bus
//!   itself up to its deadline, so a trigger frame reaches the controller with one wake-up
//!   (measured in the VM: one thread hop and its futex wake-up and context switch were most
//!   of the frame-to-command latency; BENCHMARKS.md). It keeps what the receive thread gives:
//!   bus health and error classification with rate-limited logs (the same [`Link`]),
//!   published in the same [`RxShared`]; a queue that overflows is the transport's own (the
//!   socket's receive buffer), whose drops the kernel counts (`SO_MEMINFO`).

use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::sync::Arc;
use std::time::Duration;

use crate::can::{BlockingRx, Received};

use super::clock;
use super::rx_task::{Link, RxErrorKind, RxShared, GONE_BACKOFF};

/// What a wait for a frame ended with.
#[derive(Debug)]
pub(crate) enum Wait {
    /// A frame (its time already on CLOCK_MONOTONIC).
    Frame(Received),
    /// The deadline came first.
    Deadline,
    /// The receive thread is gone (channel only).
    Closed,
}

/// The control thread's frame source.
pub(crate) enum FrameSource<'a> {
    /// The receive thread's channel.
    Channel(ChannelRx<'a>),
    /// The control thread's own receiver.
    Inline(InlineRx<'a>),
}

impl<'a> FrameSource<'a> {
    /// Frames from the receive thread's channel.
    pub(crate) fn channel(rx: &'a Receiver<Received>) -> Self {
        FrameSource::Channel(ChannelRx { rx, run: 0, hw: 0 })
    }

    /// Frames from `rx`, read on this thread; `stamp` maps its receive times to
    /// CLOCK_MONOTONIC, `shared` takes the bus health.
    pub(crate) fn inline(
        rx: &'a mut dyn BlockingRx,
        shared: Arc<RxShared>,
        stamp: fn(u64) -> u64,
    ) -> Self {
        FrameSource::Inline(InlineRx {
            rx,
            link: Link::new(shared),
            stamp,
            backoff_until_ns: 0,
        })
    }

    /// The next frame, waiting until `deadline_ns` (CLOCK_MONOTONIC) at most.
    pub(crate) fn wait_until(&mut self, deadline_ns: u64) -> Wait {
        match self {
            FrameSource::Channel(c) => c.wait_until(deadline_ns),
            FrameSource::Inline(i) => i.wait_until(deadline_ns),
        }
    }

    /// The next frame already queued, if any.
    pub(crate) fn try_take(&mut self) -> Option<Received> {
        match self {
            FrameSource::Channel(c) => c.try_take(),
            FrameSource::Inline(i) => i.try_take(),
        }
    }

    /// The most frames found queued at once since start: frames taken back to back before
    /// the queue was found empty (the channel; inline, the transport's receive queue).
    pub(crate) fn queue_high_water(&self) -> u64 {
        match self {
            FrameSource::Channel(c) => c.hw,
            FrameSource::Inline(i) => i.rx.queue_high_water(),
        }
    }
}

/// The receive thread's channel, with the run of frames taken since it was last empty.
pub(crate) struct ChannelRx<'a> {
    rx: &'a Receiver<Received>,
    run: u64,
    hw: u64,
}

impl ChannelRx<'_> {
    fn took(&mut self, r: Received) -> Received {
        self.run += 1;
        self.hw = self.hw.max(self.run);
        r
    }

    fn wait_until(&mut self, deadline_ns: u64) -> Wait {
        let now = clock::now_ns();
        if now >= deadline_ns {
            return Wait::Deadline;
        }
        match self
            .rx
            .recv_timeout(Duration::from_nanos(deadline_ns - now))
        {
            Ok(r) => Wait::Frame(self.took(r)),
            Err(RecvTimeoutError::Timeout) => {
                self.run = 0;
                Wait::Deadline
            }
            Err(RecvTimeoutError::Disconnected) => Wait::Closed,
        }
    }

    fn try_take(&mut self) -> Option<Received> {
        match self.rx.try_recv() {
            Ok(r) => Some(self.took(r)),
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => {
                self.run = 0;
                None
            }
        }
    }
}

/// The control thread's own receiver.
pub(crate) struct InlineRx<'a> {
    rx: &'a mut dyn BlockingRx,
    link: Link,
    stamp: fn(u64) -> u64,
    /// After an error saying the interface is gone: no receive before this (a transport that
    /// keeps failing at once must not spin the thread).
    backoff_until_ns: u64,
}

impl InlineRx<'_> {
    fn wait_until(&mut self, deadline_ns: u64) -> Wait {
        loop {
            let now = clock::now_ns();
            if now >= deadline_ns {
                return Wait::Deadline;
            }
            if now < self.backoff_until_ns {
                clock::sleep_until_ns(self.backoff_until_ns.min(deadline_ns));
                continue;
            }
            match self
                .rx
                .recv_timeout(Duration::from_nanos(deadline_ns - now))
            {
                Ok(Some(ev)) => {
                    if let Some(r) = self.link.event(ev) {
                        return Wait::Frame(self.stamped(r));
                    }
                }
                Ok(None) => return Wait::Deadline,
                Err(e) => self.failed(&e, now),
            }
        }
    }

    fn try_take(&mut self) -> Option<Received> {
        if self.backoff_until_ns != 0 && clock::now_ns() < self.backoff_until_ns {
            return None;
        }
        loop {
            match self.rx.recv_queued() {
                Ok(Some(ev)) => {
                    if let Some(r) = self.link.event(ev) {
                        return Some(self.stamped(r));
                    }
                }
                Ok(None) => return None,
                Err(e) => {
                    self.failed(&e, clock::now_ns());
                    return None;
                }
            }
        }
    }

    fn stamped(&self, r: Received) -> Received {
        Received {
            frame: r.frame,
            t_ns: (self.stamp)(r.t_ns),
        }
    }

    fn failed(&mut self, e: &crate::can::BusError, now_ns: u64) {
        if self.link.error(e) == RxErrorKind::Gone {
            self.backoff_until_ns = now_ns + GONE_BACKOFF.as_nanos() as u64;
        }
    }
}
