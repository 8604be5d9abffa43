//! The end of a run: release the brake along the envelope's ramp, then send the safe command
//! as the last frame, retrying for a bounded time while the transmit queue is full, and say
//! truthfully whether it went out.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Duration;

use crate::can::{BusTx, Frame, SendOutcome};

use super::clock;
use super::control_loop::ControlLoop;
use super::loop_thread::EndReason;

/// How long the safe command is retried while the transmit queue is full: long enough for a
/// controller to drain a full queue at 500 kbit/s (about 100 frames in 25 ms), short enough
/// that a stop does not hang on a dead bus.
pub const SAFE_RETRY_NS: u64 = 100_000_000;

/// Pause between attempts.
const RETRY_PAUSE: Duration = Duration::from_micros(500);

/// Whether the safe command went out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum SafeSend {
    /// Sent, after this many attempts.
    Sent { attempts: u32 },
    /// Not sent: the attempts made and the last reason.
    NotSent { attempts: u32, reason: String },
}

/// Ticks the loop as stopping (a cancel every tick), once per period, until the envelope's
/// command is the safe command or `max_ticks` ticks ran; returns the ticks run. `tick` runs
/// one tick at the given time and sends its frames.
pub(crate) fn release<F: FnMut(&mut ControlLoop, u64)>(
    lp: &mut ControlLoop,
    period_ns: u64,
    max_ticks: u32,
    mut tick: F,
) -> u32 {
    lp.begin_stop();
    let mut deadline = clock::now_ns();
    let mut n = 0;
    while lp.last_command() != lp.safe_command() && n < max_ticks {
        deadline += period_ns;
        clock::sleep_until_ns(deadline);
        tick(lp, deadline);
        n += 1;
    }
    n
}

/// Sends `frame`, retrying a dropped send for up to `retry_ns`. An `Err` from the transport
/// (retrying cannot fix it) or a panicking sender ends the attempts at once.
pub(crate) fn send_safe<T: BusTx>(tx: &T, frame: &Frame, retry_ns: u64) -> SafeSend {
    let start = clock::now_ns();
    let mut attempts = 0;
    loop {
        attempts += 1;
        let reason = match catch_unwind(AssertUnwindSafe(|| tx.try_send(frame))) {
            Ok(Ok(SendOutcome::Sent)) => return SafeSend::Sent { attempts },
            Ok(Ok(SendOutcome::Dropped(r))) => format!("dropped: {r:?}"),
            Ok(Err(e)) => {
                return SafeSend::NotSent {
                    attempts,
                    reason: e.to_string(),
                }
            }
            Err(_) => {
                return SafeSend::NotSent {
                    attempts,
                    reason: "the sender panicked".into(),
                }
            }
        };
        if clock::now_ns().saturating_sub(start) >= retry_ns {
            return SafeSend::NotSent { attempts, reason };
        }
        std::thread::sleep(RETRY_PAUSE);
    }
}

/// Logs how the loop ended and whether the safe command went out.
pub(crate) fn report(safe: &SafeSend, why: &EndReason, release_ticks: u32, last_state: &str) {
    match safe {
        SafeSend::Sent { attempts } => tracing::info!(
            last_state,
            release_ticks,
            attempts,
            ?why,
            "safe command sent; control loop stopped"
        ),
        SafeSend::NotSent { attempts, reason } => tracing::error!(
            last_state,
            release_ticks,
            attempts,
            ?why,
            "the safe command could NOT be sent ({reason}); control loop stopped"
        ),
    }
}
