//! The control thread: the only thread that sends. Each tick it takes the received frames,
//! runs the first half of the control period ([`ControlLoop::command`]), sends ACTUATOR_CMD,
//! then the second half ([`ControlLoop::complete`]: the controller's update, IMCD_STATUS when
//! due), sends IMCD_STATUS and feeds the watchdog's health.
//!
//! - Timer trigger: absolute deadlines ([`Ticker`]).
//! - Frame trigger: a tick per trigger frame (the speed source's), and at the latest at a
//!   deadline whatever else arrives: the staleness window after a frame-triggered tick, one
//!   period after a deadline tick (so a lost trigger frame still gets a tick per period, the
//!   stale-input fault and the envelope's release in periods). Trigger frames queued behind
//!   a slow tick are overruns, as skipped deadlines are in timer mode. Over a receiver that
//!   can wait on this thread the loop receives itself ([`FrameSource`]).
//!
//! Either way the thread also ends on SIGTERM/SIGINT ([`super::shutdown::requested`]), on the
//! stop flag, when the receive thread has died, or by the deadline-miss policy; then, or after
//! a panic, [`super::safe_stop`] sends the safe command last.

use std::ops::ControlFlow;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::can::{BusTx, Frame, Received, SendOutcome};
use crate::safety::BusHealth;

use super::clock;
use super::config::{Config, DeadlineMissPolicy, Trigger};
use super::control_loop::{ControlLoop, LoopHealth};
use super::frame_source::{FrameSource, Wait};
use super::health::{LoopHealth as SharedHealth, OverrunWindow};
use super::logging::{self, RateLimited};
use super::rx_task::RxShared;
use super::safe_stop::{self, SafeSend};
use super::ticker::{self, LoopStats, Ticker};

/// How the control thread runs: the run-time part of the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopOptions {
    /// The loop period, ns.
    pub period_ns: u64,
    /// Timer- or frame-triggered.
    pub trigger: Trigger,
    /// Frame trigger: how long after a frame-triggered tick to tick anyway, ns.
    pub stale_wait_ns: u64,
    /// Overrun supervision: the window, in periods.
    pub overrun_window_periods: u32,
    /// Overrun supervision: overruns tolerated in the window.
    pub overrun_limit: u32,
    /// What to do when the loop is unhealthy.
    pub policy: DeadlineMissPolicy,
    /// Period of the "loop timing" log line, ns (0: never).
    pub report_every_ns: u64,
    /// SCHED_FIFO priority of the thread, if any.
    pub fifo_priority: Option<u8>,
    /// Consecutive ticks with every frame dropped on send before SEND_FAILED.
    pub send_fail_periods: u32,
    /// On stop: at most this many ticks of the envelope's brake release before the safe
    /// command (the envelope needs `safety.fault_periods`).
    pub release_ticks: u32,
    /// On stop: how long to retry the safe command while the transmit queue is full, ns.
    pub safe_retry_ns: u64,
}

impl LoopOptions {
    /// The options a configuration asks for.
    pub fn from_config(cfg: &Config) -> Self {
        let period_ns = cfg.run_loop.period_ns();
        LoopOptions {
            period_ns,
            trigger: cfg.run_loop.trigger,
            stale_wait_ns: period_ns.saturating_mul(u64::from(cfg.bus.stale_periods.max(1))),
            overrun_window_periods: cfg.run_loop.overrun_window_periods,
            overrun_limit: cfg.run_loop.overrun_limit,
            policy: cfg.run_loop.deadline_miss_policy,
            report_every_ns: u64::from(cfg.telemetry.loop_report_period_s) * 1_000_000_000,
            fifo_priority: cfg.run_loop.sched_fifo_priority,
            // The actuator's view: ACTUATOR_CMD missing as long as an input may be missing.
            send_fail_periods: cfg.bus.stale_periods.max(1),
            release_ticks: cfg.safety.fault_periods + 1,
            safe_retry_ns: safe_stop::SAFE_RETRY_NS,
        }
    }
}

/// Why the control thread ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) enum EndReason {
    /// The stop flag was set.
    Stopped,
    /// SIGTERM or SIGINT.
    Signal,
    /// The deadline-miss policy is "exit": overruns in the window.
    DeadlineMiss(u32),
    /// The receive thread ended while the loop ran.
    ReceiveEnded,
    /// The loop panicked (the message).
    Panicked(String),
}

/// How the control thread ended.
#[derive(Debug)]
pub(crate) struct LoopEnd {
    pub why: EndReason,
    pub stats: LoopStats,
    pub safe: SafeSend,
    /// The receive queue's high-water mark, frames.
    pub rx_queue_hw: u64,
    /// Frames the transport dropped before they were read (kernel: `SO_MEMINFO`).
    pub rx_dropped: u64,
}

/// Runs the loop on the calling thread until it has to end, then sends the safe command:
/// after the envelope's brake release if the loop ended normally, at once after a panic.
pub(crate) fn run<T: BusTx>(
    lp: &mut ControlLoop,
    tx: &T,
    frames: &mut FrameSource<'_>,
    opts: &LoopOptions,
    stop: &AtomicBool,
    health: Arc<SharedHealth>,
    rx: Arc<RxShared>,
) -> LoopEnd {
    if let Some(p) = opts.fifo_priority {
        super::rt::set_fifo_priority_or_warn(p);
    }
    // For a loop that panics inside its own encoder: a safe command encoded while it worked.
    let fallback = lp.safe_frame();
    let mut stats = Box::<LoopStats>::default();
    let mut state = LoopState::new(opts, health, rx);
    let run = catch_unwind(AssertUnwindSafe(|| match opts.trigger {
        Trigger::Timer => timer_triggered(lp, tx, &mut *frames, &mut state, stop, &mut stats),
        Trigger::Frame => frame_triggered(lp, tx, &mut *frames, &mut state, stop, &mut stats),
    }));
    let why = match run {
        Ok(why) => why,
        Err(p) => EndReason::Panicked(panic_text(p.as_ref())),
    };
    if why == EndReason::Signal {
        tracing::info!("stop requested (SIGTERM/SIGINT)");
    }
    let mut release_ticks = 0;
    if !matches!(why, EndReason::Panicked(_)) {
        let ramp = catch_unwind(AssertUnwindSafe(|| {
            safe_stop::release(lp, opts.period_ns, opts.release_ticks, |lp, now_ns| {
                state.drain(&mut *frames, lp);
                state.tick(lp, tx, now_ns, stats.overruns, 0, &stats);
            })
        }));
        release_ticks = ramp.unwrap_or(0);
    }
    let frame = catch_unwind(AssertUnwindSafe(|| lp.safe_frame())).unwrap_or(fallback);
    let safe = safe_stop::send_safe(tx, &frame, opts.safe_retry_ns);
    safe_stop::report(&safe, &why, release_ticks, &lp.state().to_string());
    LoopEnd {
        why,
        stats: *stats,
        safe,
        rx_queue_hw: frames.queue_high_water(),
        rx_dropped: tx.stats().rx_dropped,
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".to_string())
}

fn timer_triggered<T: BusTx>(
    lp: &mut ControlLoop,
    tx: &T,
    frames: &mut FrameSource<'_>,
    state: &mut LoopState,
    stop: &AtomicBool,
    stats: &mut LoopStats,
) -> EndReason {
    let ticker = Ticker::new(state.period_ns).unwrap_or_else(|_| unreachable!("validated rate"));
    let mut why = EndReason::Stopped;
    ticker.run(&mut ticker::MonotonicClock, stop, stats, |info| {
        if let Some(w) = state.end_requested(stop) {
            why = w;
            return ControlFlow::Break(());
        }
        state.drain(&mut *frames, lp);
        state.tick(
            lp,
            tx,
            info.deadline_ns,
            info.overruns_total,
            info.lateness_ns,
            info.stats,
        );
        match state.failed {
            Some(n) => {
                why = EndReason::DeadlineMiss(n);
                ControlFlow::Break(())
            }
            None => ControlFlow::Continue(()),
        }
    });
    why
}

fn frame_triggered<T: BusTx>(
    lp: &mut ControlLoop,
    tx: &T,
    frames: &mut FrameSource<'_>,
    state: &mut LoopState,
    stop: &AtomicBool,
    stats: &mut LoopStats,
) -> EndReason {
    let period = state.period_ns;
    let mut last_tick = clock::now_ns();
    let mut by_frame = true;
    loop {
        if let Some(why) = state.end_requested(stop) {
            return why;
        }
        let deadline = last_tick
            + if by_frame {
                state.stale_wait_ns
            } else {
                period
            };
        // Every frame is taken on the way; only a trigger frame ends the wait early.
        let mut trigger_t = None;
        loop {
            match frames.wait_until(deadline) {
                Wait::Frame(r) => {
                    if state.take(lp, &r) {
                        trigger_t = Some(r.t_ns);
                        break;
                    }
                }
                Wait::Deadline => break,
                // The receive thread is gone; end_requested says so at the next tick.
                Wait::Closed => {
                    clock::sleep_until_ns(deadline);
                    break;
                }
            }
        }
        // Trigger frames queued behind this one did not get a tick of their own: overruns.
        let mut missed = 0;
        while let Some(r) = frames.try_take() {
            if state.take(lp, &r) {
                missed += 1;
                trigger_t = Some(r.t_ns);
            }
        }
        let wake = clock::now_ns();
        let (lateness_ns, skipped) = match trigger_t {
            Some(t) => (wake.saturating_sub(t), missed),
            None => {
                let late = wake.saturating_sub(deadline);
                (late, missed + late / period)
            }
        };
        stats.overruns += skipped;
        stats.lateness.record(lateness_ns);
        state.queue_hw = frames.queue_high_water();
        state.tick(lp, tx, wake, stats.overruns, lateness_ns, stats);
        let end = clock::now_ns();
        stats.compute.record(end.saturating_sub(wake));
        stats.ticks += 1;
        last_tick = wake;
        by_frame = trigger_t.is_some();
        if let Some(n) = state.failed {
            return EndReason::DeadlineMiss(n);
        }
    }
}

/// The loop thread's bookkeeping around [`ControlLoop`].
struct LoopState {
    period_ns: u64,
    stale_wait_ns: u64,
    window: OverrunWindow,
    bus: BusHealth,
    health: Arc<SharedHealth>,
    rx: Arc<RxShared>,
    state_log: RateLimited,
    report_every: u64,
    next_report_ns: u64,
    policy: DeadlineMissPolicy,
    failed: Option<u32>,
    send_drops: u64,
    /// Consecutive ticks whose every frame was dropped.
    unsent_ticks: u32,
    send_fail_periods: u32,
    /// The receive queue's high-water mark, frames ([`FrameSource::queue_high_water`]).
    queue_hw: u64,
}

impl LoopState {
    fn new(opts: &LoopOptions, health: Arc<SharedHealth>, rx: Arc<RxShared>) -> Self {
        LoopState {
            period_ns: opts.period_ns,
            stale_wait_ns: opts.stale_wait_ns,
            window: OverrunWindow::new(opts.overrun_window_periods, opts.overrun_limit),
            bus: BusHealth::Ok,
            health,
            rx,
            state_log: RateLimited::new(Duration::from_millis(200)),
            report_every: opts.report_every_ns,
            next_report_ns: 0,
            policy: opts.policy,
            failed: None,
            send_drops: 0,
            unsent_ticks: 0,
            send_fail_periods: opts.send_fail_periods.max(1),
            queue_hw: 0,
        }
    }

    /// Why the loop must end now, if it must.
    fn end_requested(&self, stop: &AtomicBool) -> Option<EndReason> {
        if super::shutdown::requested() {
            Some(EndReason::Signal)
        } else if stop.load(Ordering::Acquire) {
            Some(EndReason::Stopped)
        } else if !self.rx.alive() {
            tracing::error!("the receive thread ended; stopping");
            Some(EndReason::ReceiveEnded)
        } else {
            None
        }
    }

    /// Takes one frame; true when it is the one the frame-triggered loop steps on.
    fn take(&mut self, lp: &mut ControlLoop, r: &Received) -> bool {
        let role = lp.on_frame(r);
        lp.inputs().steps_loop(role)
    }

    fn drain(&mut self, frames: &mut FrameSource<'_>, lp: &mut ControlLoop) {
        while let Some(r) = frames.try_take() {
            lp.on_frame(&r);
        }
        self.queue_hw = frames.queue_high_water();
    }

    /// Sends `f`; false (and counted) when it was not sent.
    fn send<T: BusTx>(&mut self, tx: &T, f: &Frame) -> bool {
        let sent = matches!(tx.try_send(f), Ok(SendOutcome::Sent));
        if !sent {
            self.send_drops += 1;
        }
        sent
    }

    fn send_ok(&self) -> bool {
        self.unsent_ticks < self.send_fail_periods
    }

    /// One tick at `now_ns`: health, the control tick, the sends, the logs.
    fn tick<T: BusTx>(
        &mut self,
        lp: &mut ControlLoop,
        tx: &T,
        now_ns: u64,
        overruns_total: u64,
        lateness_ns: u64,
        stats: &LoopStats,
    ) {
        // Read here, not from the channel: a state change is never dropped with frames.
        self.bus = self.rx.bus();
        let h = LoopHealth {
            healthy: self.window.update(overruns_total),
            overruns_total,
            lateness_us: lateness_ns as f64 / 1000.0,
            bus: self.bus,
            send_ok: self.send_ok(),
        };
        // The command goes out before the rest of the tick (the controller's state update,
        // the status frame) is done.
        let cmd = lp.command(now_ns, h);
        let mut sent_any = self.send(tx, &cmd.actuator);
        let out = lp.complete(cmd);
        if let Some(f) = &out.status {
            sent_any |= self.send(tx, f);
        }
        let was_ok = self.send_ok();
        self.unsent_ticks = if sent_any {
            0
        } else {
            self.unsent_ticks.saturating_add(1)
        };
        match (was_ok, self.send_ok()) {
            (true, false) => tracing::error!(
                periods = self.unsent_ticks,
                "every frame dropped on send: SEND_FAILED"
            ),
            (false, true) => tracing::info!("frames are sent again"),
            _ => {}
        }
        if let Some(t) = out.safety.event {
            match self.state_log.allow(now_ns) {
                Some(suppressed) => {
                    tracing::warn!(from = %t.from, to = %t.to, cause = %t.cause, suppressed, "supervisor state change")
                }
                None => {
                    tracing::debug!(from = %t.from, to = %t.to, cause = %t.cause, "supervisor state change (rate-limited)")
                }
            }
        }
        if let Some(c) = out.safety.refused {
            tracing::info!(cause = %c, "engage request refused");
        }
        if let Some(r) = out.structure_refused {
            tracing::warn!(cause = %r, "engage request refused: STRUCTURE_REFUSED");
        }
        if self.window.healthy() {
            // The tick's own time (its wake-up or deadline): no extra clock read, and never
            // later than the truth, which is the watchdog's safe side.
            self.health.mark_healthy(now_ns);
        } else if self.policy == DeadlineMissPolicy::Exit {
            self.failed = Some(self.window.overruns_in_window());
        }
        if self.report_every > 0 && now_ns >= self.next_report_ns {
            self.next_report_ns = now_ns + self.report_every;
            let l = stats.lateness.summary();
            let c = stats.compute.summary();
            tracing::info!(
                ticks = stats.ticks,
                overruns = overruns_total,
                lateness_p50_us = l.p50_ns / 1000,
                lateness_p99_us = l.p99_ns / 1000,
                lateness_p999_us = stats.lateness.quantile_ns(0.999) / 1000,
                lateness_max_us = l.max_ns / 1000,
                compute_p99_us = c.p99_ns / 1000,
                rx_channel_drops = self.rx.drops.load(Ordering::Relaxed),
                rx_errors = self.rx.errors.load(Ordering::Relaxed),
                rx_queue_hw = self.queue_hw,
                // The kernel's receive-queue drops (SO_MEMINFO), read once per report.
                rx_kernel_drops = tx.stats().rx_dropped,
                send_drops = self.send_drops,
                log_lines_dropped = logging::dropped_lines(),
                state = %out.safety.state,
                "loop timing"
            );
        }
    }
}
