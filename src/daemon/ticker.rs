//! The fixed-rate loop: a dedicated thread woken at absolute deadlines.
//!
//! Deadlines advance by exactly one period from the start, so the rate never drifts. A tick
//! whose deadline passed while the previous step ran, or while the thread slept through a
//! whole period, is skipped and counted as an overrun: catching up with a burst of
//! back-to-back ticks would feed the controller samples that are not one period apart and
//! flood the bus. Each tick's wake-up lateness and compute time go into histograms; the loop
//! allocates nothing once started.

use super::clock;
use super::histogram::Histogram;
use super::rt;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// What the step closure is told about its tick.
#[derive(Clone, Copy, Debug)]
pub struct TickInfo<'a> {
    /// Deadline number since the start: deadline = start + index * period. Skipped ticks
    /// leave gaps, so consecutive steps' indices differ by 1 + the overruns between them.
    pub index: u64,
    /// This tick's deadline, CLOCK_MONOTONIC ns.
    pub deadline_ns: u64,
    /// How late the thread woke: wake - deadline, ns (always below one period).
    pub lateness_ns: u64,
    /// Ticks skipped since the start.
    pub overruns_total: u64,
    /// Timing so far (for periodic reports; reading it does not allocate).
    pub stats: &'a LoopStats,
}

/// The loop's timing record.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LoopStats {
    /// Steps run.
    pub ticks: u64,
    /// Ticks skipped.
    pub overruns: u64,
    /// Wake-up lateness (wake - deadline), ns.
    pub lateness: Histogram,
    /// Compute time (end of step - wake), ns.
    pub compute: Histogram,
}

/// Where the loop gets its time: the real monotonic clock, or a simulated one in tests.
pub trait Clock {
    /// Now, ns.
    fn now_ns(&mut self) -> u64;
    /// Blocks until `now_ns() >= deadline_ns`.
    fn sleep_until_ns(&mut self, deadline_ns: u64);
}

/// CLOCK_MONOTONIC with `clock_nanosleep(TIMER_ABSTIME)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&mut self) -> u64 {
        clock::now_ns()
    }
    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        clock::sleep_until_ns(deadline_ns)
    }
}

/// A period of zero cannot be ticked.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("the loop period must be above 0 ns")]
pub struct ZeroPeriod;

/// Runs a step closure once per period.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ticker {
    period_ns: u64,
}

impl Ticker {
    /// A ticker with the given period, ns.
    pub fn new(period_ns: u64) -> Result<Self, ZeroPeriod> {
        if period_ns == 0 {
            return Err(ZeroPeriod);
        }
        Ok(Self { period_ns })
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Calls `step` at each deadline until it returns `Break` or `stop` is set (seen within one
    /// period). The first deadline is one period after the call.
    pub fn run<C, F>(&self, clock: &mut C, stop: &AtomicBool, stats: &mut LoopStats, mut step: F)
    where
        C: Clock,
        F: FnMut(TickInfo<'_>) -> ControlFlow<()>,
    {
        let period = self.period_ns;
        let mut index = 1;
        let mut deadline = clock.now_ns() + period;
        while !stop.load(Ordering::Acquire) {
            clock.sleep_until_ns(deadline);
            let wake = clock.now_ns();
            if stop.load(Ordering::Acquire) {
                break;
            }
            // Slept through whole periods (preempted, host suspended): those ticks are gone.
            let skipped = wake.saturating_sub(deadline) / period;
            deadline += skipped * period;
            index += skipped;
            stats.overruns += skipped;

            let lateness_ns = wake.saturating_sub(deadline);
            stats.lateness.record(lateness_ns);
            let flow = step(TickInfo {
                index,
                deadline_ns: deadline,
                lateness_ns,
                overruns_total: stats.overruns,
                stats,
            });
            let end = clock.now_ns();
            stats.compute.record(end.saturating_sub(wake));
            stats.ticks += 1;
            if flow.is_break() || stop.load(Ordering::Acquire) {
                break;
            }

            // Deadlines that passed while the step ran are skipped: the next tick is the first
            // deadline still in the future.
            deadline += period;
            index += 1;
            if end > deadline {
                let skipped = (end - deadline) / period + 1;
                deadline += skipped * period;
                index += skipped;
                stats.overruns += skipped;
            }
        }
    }
}

/// Starts the loop on its own thread, named `name`, with SCHED_FIFO at `fifo_priority` when
/// given (a warning, not a failure, when not permitted). The thread returns its timing record.
pub fn spawn<F>(
    name: &str,
    ticker: Ticker,
    fifo_priority: Option<u8>,
    stop: Arc<AtomicBool>,
    step: F,
) -> std::io::Result<JoinHandle<Box<LoopStats>>>
where
    F: FnMut(TickInfo<'_>) -> ControlFlow<()> + Send + 'static,
{
    std::thread::Builder::new()
        .stack_size(super::rt::THREAD_STACK_BYTES)
        .name(name.to_owned())
        .spawn(move || {
            if let Some(priority) = fifo_priority {
                rt::set_fifo_priority_or_warn(priority);
            }
            // Allocated before the first tick, never after.
            let mut stats = Box::default();
            ticker.run(&mut MonotonicClock, &stop, &mut stats, step);
            stats
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;
    use std::rc::Rc;

    /// Simulated time: sleeping jumps to the deadline (plus an optional oversleep), and a step
    /// "computes" by advancing the shared clock.
    struct SimClock {
        now: Rc<Cell<u64>>,
        oversleep_ns: Rc<Cell<u64>>,
    }

    impl Clock for SimClock {
        fn now_ns(&mut self) -> u64 {
            self.now.get()
        }
        fn sleep_until_ns(&mut self, deadline_ns: u64) {
            let t = self.now.get().max(deadline_ns) + self.oversleep_ns.take();
            self.now.set(t);
        }
    }

    const P: u64 = 10_000_000; // 10 ms

    struct Record {
        index: u64,
        deadline_ns: u64,
        lateness_ns: u64,
        overruns_total: u64,
        start_ns: u64,
        end_ns: u64,
    }

    /// Runs `ticks` steps; `work(i)` is how long step number i (0-based) computes.
    fn simulate(
        ticks: usize,
        work: impl Fn(usize) -> u64,
        oversleep_at: Option<(usize, u64)>,
    ) -> (Vec<Record>, LoopStats) {
        let now = Rc::new(Cell::new(1_000_000_000));
        let oversleep = Rc::new(Cell::new(0));
        let mut clock = SimClock {
            now: now.clone(),
            oversleep_ns: oversleep.clone(),
        };
        let mut records: Vec<Record> = Vec::new();
        let mut stats = LoopStats::default();
        let stop = AtomicBool::new(false);
        let start = now.get();
        Ticker::new(P)
            .unwrap()
            .run(&mut clock, &stop, &mut stats, |t| {
                let i = records.len();
                let start_ns = now.get();
                now.set(start_ns + work(i));
                records.push(Record {
                    index: t.index,
                    deadline_ns: t.deadline_ns,
                    lateness_ns: t.lateness_ns,
                    overruns_total: t.overruns_total,
                    start_ns,
                    end_ns: now.get(),
                });
                if let Some((at, ns)) = oversleep_at {
                    if i + 1 == at {
                        oversleep.set(ns);
                    }
                }
                if records.len() == ticks {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            });
        for r in &records {
            assert_eq!(
                r.deadline_ns,
                start + r.index * P,
                "deadlines stay on the grid"
            );
        }
        (records, stats)
    }

    #[test]
    fn on_time_steps_tick_every_period_with_no_overrun() {
        let (r, stats) = simulate(5, |_| P / 10, None);
        let indices: Vec<u64> = r.iter().map(|r| r.index).collect();
        assert_eq!(indices, [1, 2, 3, 4, 5]);
        assert_eq!(stats.overruns, 0);
        assert_eq!(stats.ticks, 5);
        assert_eq!(stats.compute.max_ns(), P / 10);
        assert_eq!(stats.lateness.max_ns(), 0);
    }

    #[test]
    fn a_step_of_two_and_a_half_periods_skips_exactly_two_ticks_without_a_burst() {
        let (r, stats) = simulate(6, |i| if i == 2 { 5 * P / 2 } else { P / 10 }, None);
        let indices: Vec<u64> = r.iter().map(|r| r.index).collect();
        // Ticks 4 and 5 passed during the slow step 3 and are skipped; 6 runs on its deadline.
        assert_eq!(indices, [1, 2, 3, 6, 7, 8]);
        assert_eq!(stats.overruns, 2);
        assert_eq!(r[3].overruns_total, 2);
        // The tick after the slow one was still in the future when the slow step ended: it
        // started on its deadline, not back to back with the slow step.
        assert!(r[3].deadline_ns > r[2].end_ns);
        assert_eq!(r[3].start_ns, r[3].deadline_ns);
        assert_eq!(r[3].lateness_ns, 0);
        // No two steps are ever less than a period apart.
        for w in r.windows(2) {
            assert!(w[1].start_ns - w[0].start_ns >= P);
        }
    }

    #[test]
    fn oversleeping_a_whole_period_skips_the_lost_ticks_and_reports_the_remainder_as_lateness() {
        // After step 2 the thread wakes 1.5 periods late: tick 3 is lost, tick 4 runs half a
        // period late.
        let (r, stats) = simulate(4, |_| 0, Some((2, 3 * P / 2)));
        let indices: Vec<u64> = r.iter().map(|r| r.index).collect();
        assert_eq!(indices, [1, 2, 4, 5]);
        assert_eq!(stats.overruns, 1);
        assert_eq!(r[2].lateness_ns, P / 2);
        assert_eq!(r[3].lateness_ns, 0);
    }

    #[test]
    fn stop_flag_ends_the_real_loop_and_it_reports_its_timing() {
        let stop = Arc::new(AtomicBool::new(false));
        let seen = Arc::new(std::sync::atomic::AtomicU64::new(0));
        let (s, n) = (stop.clone(), seen.clone());
        let handle = spawn(
            "ticker-test",
            Ticker::new(1_000_000).unwrap(),
            None,
            stop.clone(),
            move |t| {
                // Indices only grow, whatever the machine's load.
                assert!(t.index > n.load(Ordering::Relaxed));
                n.store(t.index, Ordering::Relaxed);
                if t.stats.ticks + 1 >= 20 {
                    s.store(true, Ordering::Release);
                }
                ControlFlow::Continue(())
            },
        )
        .unwrap();
        let stats = handle.join().unwrap();
        assert_eq!(stats.ticks, 20);
        assert_eq!(stats.lateness.count(), 20);
        assert_eq!(stats.compute.count(), 20);
        // Every deadline is accounted for: run or skipped.
        assert_eq!(seen.load(Ordering::Relaxed), stats.ticks + stats.overruns);
    }

    #[test]
    fn zero_period_is_refused() {
        assert_eq!(Ticker::new(0), Err(ZeroPeriod));
    }
}
