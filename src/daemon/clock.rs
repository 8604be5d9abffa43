//! CLOCK_MONOTONIC as nanoseconds, and sleeping to an absolute deadline on it.
//!
//! Absolute deadlines (TIMER_ABSTIME) make the loop period exact on average: a relative sleep
//! would add each tick's wake-up latency and compute time to the next period.
//!
//! Kernel receive timestamps are CLOCK_REALTIME; [`RxTimeline`] moves them onto
//! CLOCK_MONOTONIC so that a wall-clock step (NTP, an operator's `date -s`) never reaches the
//! loop's staleness checks.

use std::sync::atomic::{AtomicU64, Ordering};

/// Now, in ns since an arbitrary fixed point (CLOCK_MONOTONIC: never jumps, not suspended-aware).
pub fn now_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// Now on CLOCK_REALTIME, ns since the Unix epoch (may step in either direction).
pub fn realtime_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clocks used here always exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The largest age a received frame is believed to have when it reaches imcd, ns: a frame
/// older than this on the wall clock is taken as this old. Generous (a loaded machine may
/// leave frames in the socket for many periods), because over-estimating an age is the
/// conservative side: it can only make a frame look older, and the previous-frame floor of
/// [`RxTimeline`] limits even that to one frame interval once the stream runs.
pub const MAX_RX_AGE_NS: u64 = 1_000_000_000;

/// Converts kernel receive timestamps (CLOCK_REALTIME) of one receive path to
/// CLOCK_MONOTONIC, robust to steps of the wall clock.
///
/// A frame's monotonic time is "monotonic now minus its age", the age being measured on the
/// wall clock (realtime now minus the kernel's stamp). That keeps the kernel's queueing delay,
/// but a wall-clock step between the stamp and the reading makes the age wrong: a forward step
/// makes it huge (the frame back-dated), a backward one negative. So the age is clamped to
/// `0..=MAX_RX_AGE_NS`, and the result is never earlier than the previous frame's: the loop's
/// time never moves backwards. Lock-free and allocation-free.
#[derive(Debug, Default)]
pub struct RxTimeline {
    /// The latest time returned, ns on CLOCK_MONOTONIC; 0 before the first frame.
    last_ns: AtomicU64,
}

impl RxTimeline {
    /// A timeline that has converted nothing yet.
    pub const fn new() -> Self {
        RxTimeline {
            last_ns: AtomicU64::new(0),
        }
    }

    /// The monotonic receive time of a frame the kernel stamped `t_real_ns`, with the two
    /// clocks read just now as `real_now_ns` (CLOCK_REALTIME) and `mono_now_ns`
    /// (CLOCK_MONOTONIC). Pure apart from the floor it keeps, so tests inject the readings.
    pub fn convert(&self, t_real_ns: u64, real_now_ns: u64, mono_now_ns: u64) -> u64 {
        // A negative age (the wall clock stepped back) saturates to 0: received now.
        let age = real_now_ns.saturating_sub(t_real_ns).min(MAX_RX_AGE_NS);
        let t = mono_now_ns.saturating_sub(age);
        // The floor: fetch_max returns the previous value, so the result is the larger one.
        self.last_ns.fetch_max(t, Ordering::Relaxed).max(t)
    }

    /// [`Self::convert`] with both clocks read now.
    pub fn to_monotonic(&self, t_real_ns: u64) -> u64 {
        let real_now = realtime_ns();
        let mono_now = now_ns();
        self.convert(t_real_ns, real_now, mono_now)
    }
}

/// The daemon's one receive path (`imcd-rx`).
static RX_TIMELINE: RxTimeline = RxTimeline::new();

/// A kernel receive timestamp (CLOCK_REALTIME) as CLOCK_MONOTONIC, on the process's receive
/// timeline ([`RxTimeline`]).
pub fn rx_to_monotonic(t_real_ns: u64) -> u64 {
    RX_TIMELINE.to_monotonic(t_real_ns)
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (returns at once if it has passed).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        // A signal interrupts the sleep; the deadline is absolute, so just sleep again.
        if rc != libc::EINTR {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeping_to_a_deadline_never_returns_early() {
        let start = now_ns();
        for k in 1..=5u64 {
            let deadline = start + k * 1_000_000;
            sleep_until_ns(deadline);
            assert!(now_ns() >= deadline);
        }
        // A past deadline returns without sleeping (and without hanging).
        sleep_until_ns(start);
    }

    const MS: u64 = 1_000_000;
    /// Some wall-clock time (2026) and some monotonic time, far apart as on a real machine.
    const REAL0: u64 = 1_790_000_000 * 1_000_000_000;
    const MONO0: u64 = 5_000 * 1_000_000_000;

    /// Frames every 10 ms, each read 1 ms after the kernel stamped it.
    fn steady(tl: &RxTimeline, k0: u64, n: u64, real_offset_ns: i64) -> u64 {
        let mut last = 0;
        for k in k0..k0 + n {
            let stamp = REAL0.wrapping_add_signed(real_offset_ns) + k * 10 * MS;
            let mono = MONO0 + k * 10 * MS + MS;
            last = tl.convert(stamp, stamp + MS, mono);
            assert_eq!(
                last,
                MONO0 + k * 10 * MS,
                "frame {k}: the kernel's stamp, 1 ms back"
            );
        }
        last
    }

    #[test]
    fn a_forward_wall_clock_step_in_flight_never_back_dates_a_frame() {
        let tl = RxTimeline::new();
        let prev = steady(&tl, 0, 10, 0);
        // The kernel stamps frame 10; the wall clock then jumps 1 h forward before it is read.
        let stamp = REAL0 + 100 * MS;
        let mono_now = MONO0 + 100 * MS + MS;
        let t = tl.convert(stamp, stamp + 3_600_000 * MS + MS, mono_now);
        assert!(t >= prev, "{t} is before the previous frame's {prev}");
        assert!(t <= mono_now, "never in the future");
        assert!(
            mono_now - t <= MAX_RX_AGE_NS,
            "the age is clamped ({} ns)",
            mono_now - t
        );
        // After the step the wall clock is 1 h ahead; the frames read normally again.
        steady(&tl, 11, 10, 3_600_000 * MS as i64);
    }

    #[test]
    fn a_backward_wall_clock_step_in_flight_never_dates_a_frame_in_the_future() {
        let tl = RxTimeline::new();
        let prev = steady(&tl, 0, 10, 0);
        // The wall clock jumps 1 h back between the stamp and the reading: a negative age.
        let stamp = REAL0 + 100 * MS;
        let mono_now = MONO0 + 100 * MS + MS;
        let t = tl.convert(stamp, stamp + MS - 3_600_000 * MS, mono_now);
        assert_eq!(t, mono_now, "age clamped to 0: received now");
        assert!(t >= prev);
        steady(&tl, 11, 10, -(3_600_000 * MS as i64));
    }

    #[test]
    fn receive_times_never_go_backwards() {
        let tl = RxTimeline::new();
        let prev = steady(&tl, 0, 10, 0);
        // A frame that queued 5 ms in the kernel, read right after a fresher-looking one: its
        // own age says before the previous frame, which the loop must never see.
        let stamp = REAL0 + 90 * MS - 5 * MS;
        let t = tl.convert(stamp, REAL0 + 100 * MS, MONO0 + 100 * MS);
        assert_eq!(t, prev, "held at the previous frame's time");
    }
}
