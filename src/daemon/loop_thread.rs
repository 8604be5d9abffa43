//! The control thread: the only thread that sends. Each tick it drains the receive channel,
//! runs one [`ControlLoop::tick`], sends ACTUATOR_CMD (and IMCD_STATUS) and feeds the
//! watchdog's health; timer-triggered (absolute deadlines) or frame-triggered.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

use crate::can::bus::{BusState, BusTx};
use crate::safety::BusHealth;

use super::clock;
use super::config::{Config, DeadlineMissPolicy, Trigger};
use super::control_loop::{ControlLoop, LoopHealth, TickOutput};
use super::health::{LoopHealth as SharedHealth, OverrunWindow};
use super::logging::RateLimited;
use super::rx_task::Event;
use super::ticker::{self, Ticker};

/// How the control thread runs: the run-time part of the configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopOptions {
    /// The loop period, ns.
    pub period_ns: u64,
    /// Timer- or frame-triggered.
    pub trigger: Trigger,
    /// Frame trigger: how long to wait for the trigger frame before ticking anyway, ns.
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
        }
    }
}

/// Runs the loop on the calling thread until `stop` or the deadline-miss policy ends it, then
/// sends the safe command. Returns `Some(overruns)` when the policy ended it.
pub(crate) fn run<T: BusTx>(
    lp: &mut ControlLoop,
    tx: &T,
    ev_rx: &Receiver<Event>,
    opts: &LoopOptions,
    stop: &AtomicBool,
    health: Arc<SharedHealth>,
    rx_drops: Arc<AtomicU64>,
) -> (Option<u32>, ticker::LoopStats) {
    if let Some(p) = opts.fifo_priority {
        super::rt::set_fifo_priority_or_warn(p);
    }
    let mut state = LoopState {
        window: OverrunWindow::new(opts.overrun_window_periods, opts.overrun_limit),
        bus: BusHealth::Ok,
        health,
        state_log: RateLimited::new(Duration::from_millis(200)),
        report_every: opts.report_every_ns,
        next_report_ns: 0,
        policy: opts.policy,
        failed: None,
        rx_drops,
        send_drops: 0,
    };
    let mut stats = Box::<ticker::LoopStats>::default();
    match opts.trigger {
        Trigger::Timer => {
            let ticker =
                Ticker::new(opts.period_ns).unwrap_or_else(|_| unreachable!("validated rate"));
            ticker.run(&mut ticker::MonotonicClock, stop, &mut stats, |info| {
                drain(ev_rx, lp, &mut state);
                let h = state.health_for(info.overruns_total, info.lateness_ns);
                let out = lp.tick(info.deadline_ns, h);
                state.after_tick(tx, &out, info.deadline_ns, info.overruns_total, info.stats);
                if state.failed.is_some() {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            });
        }
        Trigger::Frame => frame_triggered(
            ev_rx,
            lp,
            &mut state,
            tx,
            stop,
            Duration::from_nanos(opts.stale_wait_ns),
        ),
    }
    // The very last frame: the safe command, sent from the only sending thread.
    let safe = lp.safe_frame();
    let _ = tx.try_send(&safe);
    tracing::info!(last_state = %lp.state(), "safe command sent; control loop stopped");
    (state.failed, *stats)
}

/// Frame trigger: step when the speed-source frame arrives; if none comes within the
/// staleness window, step anyway so the watchdog and the stale-input fault still act.
fn frame_triggered<T: BusTx>(
    ev_rx: &Receiver<Event>,
    lp: &mut ControlLoop,
    state: &mut LoopState,
    tx: &T,
    stop: &AtomicBool,
    stale_wait: Duration,
) {
    let stats = ticker::LoopStats::default();
    while !stop.load(Ordering::Acquire) && state.failed.is_none() {
        let trigger = match ev_rx.recv_timeout(stale_wait) {
            Ok(ev) => state.take(lp, ev),
            Err(RecvTimeoutError::Timeout) => true,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        if !trigger {
            continue;
        }
        drain(ev_rx, lp, state);
        let now = clock::now_ns();
        let out = lp.tick(now, state.health_for(0, 0));
        state.after_tick(tx, &out, now, 0, &stats);
    }
}

/// The loop thread's bookkeeping around [`ControlLoop`].
struct LoopState {
    window: OverrunWindow,
    bus: BusHealth,
    health: Arc<SharedHealth>,
    state_log: RateLimited,
    report_every: u64,
    next_report_ns: u64,
    policy: DeadlineMissPolicy,
    failed: Option<u32>,
    rx_drops: Arc<AtomicU64>,
    send_drops: u64,
}

impl LoopState {
    /// Applies one event; true when it is a frame the frame-triggered loop steps on.
    fn take(&mut self, lp: &mut ControlLoop, ev: Event) -> bool {
        match ev {
            Event::Frame(rx) => {
                let role = lp.on_frame(&rx);
                lp.inputs().is_trigger(role)
            }
            Event::Bus(s) => {
                let new = match s {
                    BusState::BusOff => BusHealth::BusOff,
                    BusState::Down => BusHealth::Down,
                    _ => BusHealth::Ok,
                };
                if new != self.bus {
                    tracing::warn!(state = ?s, "CAN bus state changed");
                }
                self.bus = new;
                false
            }
        }
    }

    fn health_for(&mut self, overruns_total: u64, lateness_ns: u64) -> LoopHealth {
        let healthy = self.window.update(overruns_total);
        LoopHealth {
            healthy,
            overruns_total,
            lateness_us: lateness_ns as f64 / 1000.0,
            bus: self.bus,
            send_ok: true,
        }
    }

    fn after_tick<T: BusTx>(
        &mut self,
        tx: &T,
        out: &TickOutput,
        now_ns: u64,
        overruns: u64,
        stats: &ticker::LoopStats,
    ) {
        for f in std::iter::once(&out.actuator).chain(out.status.as_ref()) {
            if !matches!(tx.try_send(f), Ok(crate::can::SendOutcome::Sent)) {
                self.send_drops += 1;
            }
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
        let healthy = self.window.healthy();
        if healthy {
            self.health.mark_healthy(clock::now_ns());
        } else if self.policy == DeadlineMissPolicy::Exit {
            self.failed = Some(self.window.overruns_in_window());
        }
        if self.report_every > 0 && now_ns >= self.next_report_ns {
            self.next_report_ns = now_ns + self.report_every;
            let l = stats.lateness.summary();
            let c = stats.compute.summary();
            tracing::info!(
                ticks = stats.ticks,
                overruns,
                lateness_p50_us = l.p50_ns / 1000,
                lateness_p99_us = l.p99_ns / 1000,
                lateness_max_us = l.max_ns / 1000,
                compute_p99_us = c.p99_ns / 1000,
                rx_channel_drops = self.rx_drops.load(Ordering::Relaxed),
                send_drops = self.send_drops,
                state = %out.safety.state,
                "loop timing"
            );
        }
    }
}

fn drain(ev_rx: &Receiver<Event>, lp: &mut ControlLoop, state: &mut LoopState) {
    while let Ok(ev) = ev_rx.try_recv() {
        state.take(lp, ev);
    }
}
