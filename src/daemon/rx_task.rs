//! The receive thread: a current-thread tokio runtime that takes frames and bus events from
//! the bus and hands them to the loop thread through a bounded, preallocated channel (no lock
//! on the hot path, no allocation per frame; a full channel drops and counts).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use crate::can::bus::{BusEvent, BusRx, BusState};
use crate::can::Received;

/// What the receive task hands to the loop.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Event {
    /// A frame, its timestamp already on CLOCK_MONOTONIC.
    Frame(Received),
    /// A change of the bus state.
    Bus(BusState),
}

/// Starts the receive thread. `stamp` maps the transport's receive timestamps to
/// CLOCK_MONOTONIC ns.
pub(crate) fn spawn<R: BusRx>(
    mut rx: R,
    ev_tx: SyncSender<Event>,
    stop: Arc<AtomicBool>,
    drops: Arc<AtomicU64>,
    stamp: fn(u64) -> u64,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("imcd-rx".into())
        .spawn(move || {
            let rt = match tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
            {
                Ok(rt) => rt,
                Err(e) => {
                    tracing::error!("cannot start the receive runtime: {e}");
                    stop.store(true, Ordering::Release);
                    return;
                }
            };
            rt.block_on(async move {
                // Wakes the task so a stop request (signal flag or the loop's end) is seen.
                let mut tick = tokio::time::interval(Duration::from_millis(20));
                loop {
                    tokio::select! {
                        _ = tick.tick() => {
                            if super::shutdown::requested() {
                                tracing::info!("stop requested (SIGTERM/SIGINT)");
                                break;
                            }
                            if stop.load(Ordering::Acquire) {
                                break;
                            }
                        }
                        ev = rx.recv() => {
                            let ev = match ev {
                                Ok(BusEvent::Frame(r)) => Event::Frame(Received { frame: r.frame, t_ns: stamp(r.t_ns) }),
                                Ok(BusEvent::State(s)) => Event::Bus(s),
                                Ok(BusEvent::Restarted) => Event::Bus(BusState::Active),
                                Ok(BusEvent::Error(e)) => match e.state() {
                                    Some(s) => Event::Bus(s),
                                    None => continue,
                                },
                                Err(e) => {
                                    tracing::error!("CAN receive failed: {e}");
                                    Event::Bus(BusState::Down)
                                }
                            };
                            match ev_tx.try_send(ev) {
                                Ok(()) => {}
                                Err(TrySendError::Full(_)) => { drops.fetch_add(1, Ordering::Relaxed); }
                                Err(TrySendError::Disconnected(_)) => break,
                            }
                        }
                    }
                }
                stop.store(true, Ordering::Release);
            });
        })
}
