//! The running daemon: the bus, a receive task on tokio, the control thread (timer- or
//! frame-triggered) around [`ControlLoop`], systemd notification and watchdog, and shutdown.
//!
//! Threads:
//! - `imcd-rx` runs a current-thread tokio runtime: it receives frames and bus events and
//!   hands them to the control thread through a bounded, preallocated channel (no lock on the
//!   hot path, no allocation per frame; a full channel drops and counts). It also turns
//!   SIGTERM/SIGINT into the stop flag.
//! - `imcd-loop` is the only thread that sends: it drains the channel, runs one
//!   [`ControlLoop::tick`], sends ACTUATOR_CMD (and IMCD_STATUS), feeds the watchdog's health,
//!   and on stop sends the safe command as the very last frame.
//! - `imcd-watchdog` pings systemd while the loop is healthy.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use crate::can::bus::{BusEvent, BusRx, BusState, BusTx, FrameId, RxFilter};
use crate::can::socketcan::{SocketCanBus, SocketCanConfig};
use crate::can::{Bus, Dbc, Received};
use crate::safety::BusHealth;

use super::clock;
use super::config::{Config, DeadlineMissPolicy, Trigger};
use super::control_loop::{ControlLoop, LoopHealth, TickOutput};
use super::health::{LoopHealth as SharedHealth, OverrunWindow};
use super::logging::RateLimited;
use super::notify::{Notifier, Watchdog};
use super::setup::Prepared;
use super::ticker::{self, Ticker};

/// Why the daemon could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The DBC file could not be loaded.
    #[error("{}", cause.in_file(std::path::Path::new(path)))]
    Dbc {
        /// The path.
        path: String,
        /// The cause.
        cause: crate::can::DbcError,
    },
    /// The DBC does not carry what the loop needs.
    #[error("DBC {path}: {cause}")]
    Setup {
        /// The path.
        path: String,
        /// The cause.
        cause: super::control_loop::SetupError,
    },
    /// The CAN interface could not be opened.
    #[error(transparent)]
    Bus(#[from] crate::can::BusError),
    /// A thread could not be started.
    #[error("cannot start the {0} thread: {1}")]
    Thread(&'static str, std::io::Error),
    /// The loop missed its deadlines and the policy is to exit.
    #[error("the control loop missed its deadlines ({0} overruns in the window); safe command sent, exiting (loop.deadline_miss_policy = exit)")]
    DeadlineMiss(u32),
}

impl RunError {
    /// True for failures of the environment (bus, DBC file): exit status 69.
    pub fn is_unavailable(&self) -> bool {
        matches!(self, RunError::Dbc { .. } | RunError::Bus(_))
    }
}

/// Capacity of the receive-to-loop channel: 100 ms of traffic at 4000 frames/s.
const CHANNEL: usize = 4096;

/// What the receive task hands to the loop.
#[derive(Clone, Copy, Debug)]
enum Event {
    Frame(Received),
    Bus(BusState),
}

/// Loads the DBC and builds the control loop (before anything is opened).
pub fn build_loop(cfg: &Config, prepared: &Prepared) -> Result<(Dbc, ControlLoop), RunError> {
    let path = cfg.bus.dbc_path.display().to_string();
    let dbc = Dbc::from_file(&cfg.bus.dbc_path).map_err(|cause| RunError::Dbc {
        path: path.clone(),
        cause,
    })?;
    let lp = ControlLoop::new(&dbc, &prepared.design, &prepared.setup)
        .map_err(|cause| RunError::Setup { path, cause })?;
    Ok((dbc, lp))
}

/// Runs the daemon until SIGTERM/SIGINT (then the last frame sent is the safe command).
pub fn run(cfg: &Config, prepared: &Prepared) -> Result<(), RunError> {
    let (_dbc, mut lp) = build_loop(cfg, prepared)?;
    let ids: Vec<FrameId> = lp
        .inputs()
        .receive_ids()
        .iter()
        .map(|&(id, ext)| {
            if ext {
                FrameId::extended(id)
            } else {
                FrameId::standard(id)
            }
        })
        .collect();
    let bus = SocketCanBus::open(
        SocketCanConfig::new(cfg.bus.interface.clone()).with_filter(RxFilter::Ids(ids)),
    )?;
    let (tx, rx) = bus.split();
    tracing::info!(
        interface = %cfg.bus.interface,
        dbc = %cfg.bus.dbc_path.display(),
        rate_hz = cfg.run_loop.rate_hz,
        trigger = ?cfg.run_loop.trigger,
        "bus open, DBC loaded, design validated: {}",
        prepared.report.validation.verdict
    );
    if cfg.run_loop.mlockall {
        super::rt::lock_memory_or_warn();
    }

    let stop = Arc::new(AtomicBool::new(false));
    let rx_drops = Arc::new(AtomicU64::new(0));
    let (ev_tx, ev_rx) = sync_channel::<Event>(CHANNEL);
    let rx_thread = spawn_rx(rx, ev_tx, stop.clone(), rx_drops.clone())?;

    let notifier = Notifier::from_env().unwrap_or_else(|e| {
        tracing::warn!("{e}");
        None
    });
    let health = Arc::new(SharedHealth::new());
    let period_ns = cfg.run_loop.period_ns();
    // The watchdog thread gets its own connection to the notify socket.
    let watchdog = match Notifier::from_env() {
        Ok(Some(n)) => Watchdog::from_env(n, health.clone(), period_ns),
        _ => None,
    };
    let wd_thread = match watchdog {
        Some(w) => Some(
            w.spawn(stop.clone())
                .map_err(|e| RunError::Thread("watchdog", e))?,
        ),
        None => None,
    };

    let mut state = LoopState {
        window: OverrunWindow::new(
            cfg.run_loop.overrun_window_periods,
            cfg.run_loop.overrun_limit,
        ),
        bus: BusHealth::Ok,
        health,
        state_log: RateLimited::new(Duration::from_millis(200)),
        report_every: u64::from(cfg.telemetry.loop_report_period_s) * 1_000_000_000,
        next_report_ns: 0,
        policy: cfg.run_loop.deadline_miss_policy,
        failed: None,
        rx_drops,
        send_drops: 0,
    };
    if let Some(n) = &notifier {
        let _ = n.ready();
        let _ = n.status(&format!(
            "controlling on {} at {} Hz",
            cfg.bus.interface, cfg.run_loop.rate_hz
        ));
    }

    let loop_stop = stop.clone();
    let fifo = cfg.run_loop.sched_fifo_priority;
    let trigger = cfg.run_loop.trigger;
    let stale_wait =
        Duration::from_nanos(period_ns.saturating_mul(u64::from(cfg.bus.stale_periods.max(1))));
    let handle = std::thread::Builder::new()
        .name("imcd-loop".into())
        .spawn(move || {
            if let Some(p) = fifo {
                super::rt::set_fifo_priority_or_warn(p);
            }
            match trigger {
                Trigger::Timer => {
                    let ticker =
                        Ticker::new(period_ns).unwrap_or_else(|_| unreachable!("validated rate"));
                    let mut stats = Box::<ticker::LoopStats>::default();
                    ticker.run(
                        &mut ticker::MonotonicClock,
                        &loop_stop,
                        &mut stats,
                        |info| {
                            drain(&ev_rx, &mut lp, &mut state);
                            let h = state.health_for(info.overruns_total, info.lateness_ns);
                            let out = lp.tick(info.deadline_ns, h);
                            state.after_tick(
                                &tx,
                                &out,
                                info.deadline_ns,
                                info.overruns_total,
                                info.stats,
                            );
                            if state.failed.is_some() {
                                ControlFlow::Break(())
                            } else {
                                ControlFlow::Continue(())
                            }
                        },
                    );
                }
                Trigger::Frame => {
                    frame_triggered(&ev_rx, &mut lp, &mut state, &tx, &loop_stop, stale_wait)
                }
            }
            // The very last frame: the safe command, sent from the only sending thread.
            let safe = lp.safe_frame();
            let _ = tx.try_send(&safe);
            tracing::info!(last_state = %lp.state(), "safe command sent; control loop stopped");
            state.failed
        })
        .map_err(|e| RunError::Thread("control loop", e))?;

    let failed = handle.join().unwrap_or(None);
    stop.store(true, Ordering::Release);
    if let Some(n) = &notifier {
        let _ = n.stopping();
    }
    let _ = rx_thread.join();
    if let Some(w) = wd_thread {
        let _ = w.join();
    }
    match failed {
        Some(n) => Err(RunError::DeadlineMiss(n)),
        None => Ok(()),
    }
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

/// Kernel receive times are CLOCK_REALTIME; the loop runs on CLOCK_MONOTONIC. Shift each
/// kernel timestamp by the offset between the two clocks sampled now, which keeps the kernel's
/// queueing-delay information while making staleness immune to wall-clock steps.
fn to_monotonic(t_real_ns: u64) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid timespec; CLOCK_REALTIME always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    let real_now = ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64;
    let mono_now = clock::now_ns();
    let age = real_now.saturating_sub(t_real_ns);
    mono_now.saturating_sub(age)
}

fn spawn_rx<R: BusRx>(
    mut rx: R,
    ev_tx: SyncSender<Event>,
    stop: Arc<AtomicBool>,
    drops: Arc<AtomicU64>,
) -> Result<std::thread::JoinHandle<()>, RunError> {
    std::thread::Builder::new()
        .name("imcd-rx".into())
        .spawn(move || {
            let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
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
                                Ok(BusEvent::Frame(r)) => Event::Frame(Received { frame: r.frame, t_ns: to_monotonic(r.t_ns) }),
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
        .map_err(|e| RunError::Thread("receive", e))
}
