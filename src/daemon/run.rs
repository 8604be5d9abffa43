//! The running daemon: opens SocketCAN, then runs the receive thread ([`super::rx_task`]) and
//! the control thread ([`super::loop_thread`]) over it, with systemd notification and the
//! watchdog. [`run_on`] is the same run over any [`Bus`] (the in-memory bus in tests).
//!
//! Threads:
//! - `imcd-rx` runs a current-thread tokio runtime: it receives frames and bus events and
//!   hands them to the control thread through a bounded, preallocated channel. Not started
//!   in frame mode over a receiver that can wait on its thread (SocketCAN, the in-memory
//!   bus): there `imcd-loop` receives itself ([`super::frame_source`]).
//! - `imcd-loop` is the only thread that sends: it takes the received frames, runs one
//!   [`ControlLoop::tick`], sends ACTUATOR_CMD (and IMCD_STATUS), feeds the watchdog's health,
//!   and on stop sends the safe command as the very last frame.
//! - `imcd-watchdog` pings systemd while the loop is healthy.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::sync_channel;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::can::socketcan::{SocketCanBus, SocketCanConfig};
use crate::can::{Bus, BusRx, Dbc, Received};

use super::clock;
use super::config::{Config, Trigger};
use super::control_loop::ControlLoop;
use super::frame_source::FrameSource;
use super::health::LoopHealth as SharedHealth;
use super::loop_thread::{self, EndReason, LoopEnd, LoopOptions};
use super::notify::{Notifier, Watchdog};
use super::rx_task::{self, RxShared};
use super::safe_stop::SafeSend;
use super::setup::Prepared;

/// Why the daemon could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The DBC file could not be loaded.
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
    #[error("the control loop missed its deadlines ({0} overruns in the window); exiting (loop.deadline_miss_policy = exit)")]
    DeadlineMiss(u32),
    /// The control thread panicked (the safe command was still sent if it could be).
    #[error("the control loop panicked: {0}")]
    LoopPanicked(String),
    /// The receive thread ended while the loop ran.
    #[error("the CAN receive thread ended unexpectedly")]
    ReceiveEnded,
    /// The run ended, but the safe command could not be sent.
    #[error("the safe command could not be sent at shutdown: {0}")]
    SafeCommandNotSent(String),
}

impl RunError {
    /// True for failures of the environment (the bus, a DBC file that cannot be read): exit
    /// status 69.
    /// A DBC that was read but refused (syntax, a range its field cannot hold) is a
    /// configuration error (78): restarting cannot help, so systemd must not retry it.
    pub fn is_unavailable(&self) -> bool {
        matches!(
            self,
            RunError::Dbc {
                cause: crate::can::DbcError::Io { .. },
                ..
            } | RunError::Bus(_)
        )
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
    let lp = ControlLoop::new(&dbc, &prepared.structures, &prepared.setup)
        .map_err(|cause| RunError::Setup { path, cause })?;
    Ok((dbc, lp))
}

/// Runs the daemon until SIGTERM/SIGINT (then the last frame sent is the safe command).
pub fn run(cfg: &Config, prepared: &Prepared) -> Result<(), RunError> {
    let (_dbc, lp) = build_loop(cfg, prepared)?;
    let bus = SocketCanBus::open(
        SocketCanConfig::new(cfg.bus.interface.clone()).with_filter(lp.inputs().receive_filter()),
    )?;
    tracing::info!(
        interface = %cfg.bus.interface,
        dbc = %cfg.bus.dbc_path.display(),
        rate_hz = cfg.run_loop.rate_hz,
        trigger = ?cfg.run_loop.trigger,
        "bus open, DBC loaded, design validated: {}",
        prepared.report().validation.verdict
    );
    if prepared.structures.all_available() {
        tracing::info!("{}", prepared.structures.summary());
    } else {
        tracing::warn!("{}", prepared.structures.summary());
    }
    if !lp.inputs().has_structure() {
        tracing::warn!(
            "the DBC's {} has no STRUCTURE signal: every engage uses control.structure = {}",
            cfg.bus.messages.cruise,
            prepared.structures.configured()
        );
    }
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
    /// True when the control thread received the frames itself (frame mode over a
    /// [`crate::can::BlockingRx`]), false when the receive thread handed them over.
    pub inline_receive: bool,
    /// The receive queue's high-water mark, frames: the receive thread's channel, or inline
    /// the transport's own queue ([`crate::can::BlockingRx::queue_high_water`]).
    pub rx_queue_hw: u64,
    /// Frames the transport dropped before they were read (a full socket receive queue).
    pub rx_dropped: u64,
}

/// How long to wait for the receive thread once the loop ended: a thread stuck in a driver
/// must not keep the process (and its exit status) from systemd.
const RX_JOIN_WAIT: Duration = Duration::from_secs(1);

/// Runs the receive and control threads over `bus` until `stop` is set or SIGTERM/SIGINT
/// arrives (or the deadline-miss policy, a dead receive thread or a panic ends the run); the
/// last frame sent is the safe command. `stamp` maps the transport's receive timestamps to
/// CLOCK_MONOTONIC ns; `health` is what the watchdog reads. Every end but a requested stop
/// with the safe command sent is an error.
pub fn run_on<B: Bus>(
    bus: B,
    mut lp: ControlLoop,
    opts: &LoopOptions,
    stamp: fn(u64) -> u64,
    stop: Arc<AtomicBool>,
    health: Arc<SharedHealth>,
) -> Result<RunReport, RunError> {
    let (tx, mut rx) = bus.split();
    let shared = Arc::new(RxShared::new());
    let opts = *opts;
    let loop_stop = stop.clone();
    // Frame mode over a receiver that can wait on the calling thread: the control thread
    // receives itself (one wake-up per trigger frame, no thread hop); see frame_source.
    let inline = opts.trigger == Trigger::Frame && rx.blocking().is_some();
    if inline {
        tracing::info!("frame trigger: the control thread receives the frames itself");
    }
    let (handle, rx_thread) = if inline {
        let handle = std::thread::Builder::new()
            .stack_size(super::rt::THREAD_STACK_BYTES)
            .name("imcd-loop".into())
            .spawn(move || {
                let Some(brx) = rx.blocking() else {
                    unreachable!("checked above: the receiver waits on its thread")
                };
                let mut frames = FrameSource::inline(brx, shared.clone(), stamp);
                loop_thread::run(&mut lp, &tx, &mut frames, &opts, &loop_stop, health, shared)
            });
        (handle, None)
    } else {
        let (frame_tx, frame_rx) = sync_channel::<Received>(CHANNEL);
        let rx_thread = rx_task::spawn(rx, frame_tx, stop.clone(), shared.clone(), stamp)
            .map_err(|e| RunError::Thread("receive", e))?;
        let handle = std::thread::Builder::new()
            .stack_size(super::rt::THREAD_STACK_BYTES)
            .name("imcd-loop".into())
            .spawn(move || {
                let mut frames = FrameSource::channel(&frame_rx);
                loop_thread::run(&mut lp, &tx, &mut frames, &opts, &loop_stop, health, shared)
            });
        (handle, Some(rx_thread))
    };
    let handle = match handle {
        Ok(h) => h,
        Err(e) => {
            stop.store(true, Ordering::Release);
            return Err(RunError::Thread("control loop", e));
        }
    };
    // The loop thread catches its own panics; this is for one in its very last steps.
    let end = handle.join().unwrap_or_else(|_| LoopEnd {
        why: EndReason::Panicked("while stopping".into()),
        stats: Default::default(),
        rx_queue_hw: 0,
        rx_dropped: 0,
        safe: SafeSend::NotSent {
            attempts: 0,
            reason: "the control loop panicked while stopping".into(),
        },
    });
    stop.store(true, Ordering::Release);
    if let Some(rx_thread) = rx_thread {
        let t = Instant::now();
        while !rx_thread.is_finished() && t.elapsed() < RX_JOIN_WAIT {
            std::thread::sleep(Duration::from_millis(5));
        }
        if rx_thread.is_finished() {
            let _ = rx_thread.join();
        } else {
            tracing::warn!("the receive thread did not stop within {RX_JOIN_WAIT:?}; leaving it");
        }
    }
    let report = RunReport {
        stats: end.stats,
        inline_receive: inline,
        rx_queue_hw: end.rx_queue_hw,
        rx_dropped: end.rx_dropped,
    };
    match (end.why, end.safe) {
        (EndReason::Panicked(m), _) => Err(RunError::LoopPanicked(m)),
        (_, SafeSend::NotSent { reason, .. }) => Err(RunError::SafeCommandNotSent(reason)),
        (EndReason::DeadlineMiss(n), _) => Err(RunError::DeadlineMiss(n)),
        (EndReason::ReceiveEnded, _) => Err(RunError::ReceiveEnded),
        (EndReason::Stopped | EndReason::Signal, _) => Ok(report),
    }
}

/// Kernel receive times are CLOCK_REALTIME; the loop runs on CLOCK_MONOTONIC (see
/// [`clock::RxTimeline`] for how a wall-clock step is kept out of the loop's time).
fn to_monotonic(t_real_ns: u64) -> u64 {
    clock::rx_to_monotonic(t_real_ns)
}
