//! The running daemon: opens SocketCAN, then runs the receive thread ([`super::rx_task`]) and
//! the control thread ([`super::loop_thread`]) over it, with systemd notification and the
//! watchdog. [`run_on`] is the same run over any [`Bus`] (the in-memory bus in tests).
//!
//! Threads:
//! - `imcd-rx` runs a current-thread tokio runtime: it receives frames and bus events and
//!   hands them to the control thread through a bounded, preallocated channel.
//! - `imcd-loop` is the only thread that sends: it drains the channel, runs one
//!   [`ControlLoop::tick`], sends ACTUATOR_CMD (and IMCD_STATUS), feeds the watchdog's health,
//!   and on stop sends the safe command as the very last frame.
//! - `imcd-watchdog` pings systemd while the loop is healthy.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::sync_channel;
use std::sync::Arc;

use crate::can::bus::{FrameId, RxFilter};
use crate::can::socketcan::{SocketCanBus, SocketCanConfig};
use crate::can::{Bus, Dbc};

use super::clock;
use super::config::Config;
use super::control_loop::ControlLoop;
use super::health::LoopHealth as SharedHealth;
use super::loop_thread::{self, LoopOptions};
use super::notify::{Notifier, Watchdog};
use super::rx_task::{self, Event};
use super::setup::Prepared;

/// Why the daemon could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The DBC file could not be loaded (its error names the file).
    #[error("{cause}")]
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
    let (_dbc, lp) = build_loop(cfg, prepared)?;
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
    let notifier = Notifier::from_env().unwrap_or_else(|e| {
        tracing::warn!("{e}");
        None
    });
    let health = Arc::new(SharedHealth::new());
    let opts = LoopOptions::from_config(cfg);
    // The watchdog thread gets its own connection to the notify socket.
    let watchdog = match Notifier::from_env() {
        Ok(Some(n)) => Watchdog::from_env(n, health.clone(), opts.period_ns),
        _ => None,
    };
    let wd_thread = match watchdog {
        Some(w) => Some(
            w.spawn(stop.clone())
                .map_err(|e| RunError::Thread("watchdog", e))?,
        ),
        None => None,
    };
    if let Some(n) = &notifier {
        let _ = n.ready();
        let _ = n.status(&format!(
            "controlling on {} at {} Hz",
            cfg.bus.interface, cfg.run_loop.rate_hz
        ));
    }
    let result = run_on(bus, lp, &opts, to_monotonic, stop.clone(), health).map(|_| ());
    stop.store(true, Ordering::Release);
    if let Some(n) = &notifier {
        let _ = n.stopping();
    }
    if let Some(w) = wd_thread {
        let _ = w.join();
    }
    result
}

/// How a run ended well.
#[derive(Clone, Debug, Default)]
pub struct RunReport {
    /// The control thread's timing record.
    pub stats: super::ticker::LoopStats,
}

/// Runs the receive and control threads over `bus` until `stop` is set or SIGTERM/SIGINT
/// arrives (or the deadline-miss policy ends the run); the last frame sent is the safe
/// command. `stamp` maps the transport's receive timestamps to CLOCK_MONOTONIC ns; `health`
/// is what the watchdog reads.
pub fn run_on<B: Bus>(
    bus: B,
    mut lp: ControlLoop,
    opts: &LoopOptions,
    stamp: fn(u64) -> u64,
    stop: Arc<AtomicBool>,
    health: Arc<SharedHealth>,
) -> Result<RunReport, RunError> {
    let (tx, rx) = bus.split();
    let rx_drops = Arc::new(AtomicU64::new(0));
    let (ev_tx, ev_rx) = sync_channel::<Event>(CHANNEL);
    let rx_thread = rx_task::spawn(rx, ev_tx, stop.clone(), rx_drops.clone(), stamp)
        .map_err(|e| RunError::Thread("receive", e))?;
    let loop_stop = stop.clone();
    let opts = *opts;
    let handle = std::thread::Builder::new()
        .name("imcd-loop".into())
        .spawn(move || loop_thread::run(&mut lp, &tx, &ev_rx, &opts, &loop_stop, health, rx_drops))
        .map_err(|e| RunError::Thread("control loop", e))?;
    let (failed, stats) = handle.join().unwrap_or_default();
    stop.store(true, Ordering::Release);
    let _ = rx_thread.join();
    match failed {
        Some(n) => Err(RunError::DeadlineMiss(n)),
        None => Ok(RunReport { stats }),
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
