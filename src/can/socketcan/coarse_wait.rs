//! How long the blocking receive may sleep in one `recvmmsg` under `SO_RCVTIMEO`.
//!
//! The frame-triggered loop waits for its trigger frame up to a deadline. `ppoll` keeps that
//! deadline to the microsecond but costs a system call of its own before each read: a frame
//! wakes the `ppoll`, which returns, and only the next call reads it. A blocking `recvmmsg`
//! reads the frame in the call that was woken (measured in the icount VM: 1.8 us less from
//! frame in to frame out, BENCHMARKS.md), but its only timeout, `SO_RCVTIMEO`, counts in
//! kernel ticks (jiffies), rounded up, on the timer wheel, which fires up to an eighth late
//! for long timeouts. So the wait is split: a blocking read whose timeout is sure to end
//! before the deadline (the budget below), then `ppoll` for whatever is left, exactly as
//! before. In steady running the trigger arrives during the blocking read.
//!
//! Kernel model the budget is built on (kernel/time/timer.c, net/core/sock.c): a timeout of
//! `t` is rounded up to whole ticks `n = ceil(t / tick)`; the sleep ends at the timer-wheel
//! bucket at or after `n` ticks from the current tick, which is at most `n / 8` ticks later
//! (levels above the first are 8, 64, ... ticks coarse) plus the tick in progress. So it
//! ends no later than `(n + n / 8 + 1) * tick` after the call.

use std::time::Duration;

/// The latest a blocking read under `SO_RCVTIMEO = timeout` can end, by the model above (the
/// tests hold [`budget`] to it).
#[cfg(test)]
pub(super) fn latest_end(timeout: Duration, tick: Duration) -> Duration {
    let n = timeout.as_nanos().div_ceil(tick.as_nanos());
    let ticks = n + n / 8 + 1;
    Duration::from_nanos((ticks * tick.as_nanos()).min(u64::MAX as u128) as u64)
}

/// The longest `SO_RCVTIMEO`, in whole ticks, whose read is sure to end within `left`; `None`
/// when not even one tick fits (the wait is then all `ppoll`). `tick` is the kernel's tick as
/// the socket reports it ([`super::sys::timeout_tick`]).
pub(super) fn budget(left: Duration, tick: Duration) -> Option<Duration> {
    if tick.is_zero() {
        return None;
    }
    let t = tick.as_nanos();
    // The largest n with (n + floor(n/8) + 1) t <= left: from below by n <= m * 8/9 (m =
    // whole ticks left minus the one in progress), then up while floor(n/8) allows.
    let m = (left.as_nanos() / t).checked_sub(1)?;
    let fits = |n: u128| n + n / 8 <= m;
    let mut n = m * 8 / 9;
    while fits(n + 1) {
        n += 1;
    }
    if n == 0 {
        return None;
    }
    Some(Duration::from_nanos((n * t).min(u64::MAX as u128) as u64))
}

/// The `SO_RCVTIMEO` to set before a blocking read with `budget` to spend, when the one set
/// (`current`) does not do: it would outlast the budget, or is under half of it (every read
/// would then time out early and take a second wait). `None`: keep `current`. Steady running
/// (a trigger each period, the budget a few microseconds shorter or longer each time) keeps
/// one setting, so the `setsockopt` is rare and never between a frame and its command.
pub(super) fn retune(
    current: Option<Duration>,
    budget: Duration,
    tick: Duration,
) -> Option<Duration> {
    match current {
        Some(c) if c <= budget && c.saturating_mul(2) >= budget => None,
        // One tick less than the budget: the next few budgets, a little shorter, still fit.
        _ => Some(budget.saturating_sub(tick).max(tick).min(budget)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    // Every budget, for the ticks of HZ = 1000, 300, 250 and 100, ends by the deadline
    // under the kernel model, and is not needlessly short: one tick more would not.
    #[test]
    fn the_budget_ends_before_the_deadline_and_is_the_longest_that_does() {
        for tick_us in [1000u64, 3333, 4000, 10_000] {
            let tick = Duration::from_micros(tick_us);
            for left_us in (0..3_000_000u64).step_by(997) {
                let left = Duration::from_micros(left_us);
                match budget(left, tick) {
                    Some(b) => {
                        assert!(b >= tick, "{tick:?} {left:?}");
                        assert!(latest_end(b, tick) <= left, "{tick:?} {left:?}: {b:?}");
                        // Whole ticks, so the kernel's rounding adds nothing.
                        assert_eq!(b.as_nanos() % tick.as_nanos(), 0);
                        assert!(
                            latest_end(b + tick, tick) > left,
                            "{tick:?} {left:?}: {b:?}"
                        );
                    }
                    None => assert!(latest_end(tick, tick) > left, "{tick:?} {left:?}"),
                }
            }
        }
    }

    #[test]
    fn latest_end_follows_the_timer_wheel() {
        let tick = 4 * MS;
        // 1 us rounds up to one tick, plus the tick in progress.
        assert_eq!(latest_end(Duration::from_micros(1), tick), 8 * MS);
        // 64 ticks: 8 more for the second wheel level, plus one.
        assert_eq!(latest_end(256 * MS, tick), (64 + 8 + 1) * tick);
    }

    #[test]
    fn the_shipped_loop_rates_get_a_blocking_read() {
        // 100 Hz, staleness after 5 periods: 50 ms to the deadline after a trigger.
        assert!(budget(50 * MS, 4 * MS).unwrap() > 10 * MS);
        // 1 kHz, 20 periods: 20 ms, the next trigger due in 1 ms.
        assert!(budget(20 * MS, 4 * MS).unwrap() > MS);
        // One period after a deadline tick at 100 Hz: one tick blocking, the rest ppoll.
        assert_eq!(budget(10 * MS, 4 * MS), Some(4 * MS));
        // Under two ticks left: all ppoll.
        assert_eq!(budget(7 * MS, 4 * MS), None);
    }

    #[test]
    fn retune_keeps_a_fitting_timeout_and_replaces_the_rest() {
        let tick = 4 * MS;
        assert_eq!(retune(None, 40 * MS, tick), Some(36 * MS));
        assert_eq!(retune(Some(36 * MS), 40 * MS, tick), None);
        assert_eq!(retune(Some(36 * MS), 36 * MS, tick), None);
        // Would outlast the budget.
        assert_eq!(retune(Some(36 * MS), 32 * MS, tick), Some(28 * MS));
        // Under half of it.
        assert_eq!(retune(Some(8 * MS), 40 * MS, tick), Some(36 * MS));
        // A budget of one tick gets one tick.
        assert_eq!(retune(Some(8 * MS), 4 * MS, tick), Some(4 * MS));
    }
}
