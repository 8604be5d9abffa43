//! `imcctl monitor IFACE [--dbc FILE] [--once] [--timeout SECS]`: the bus, read-only, into
//! `imcd::offline::monitor::Monitor`, redrawn at the status rate.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use imcd::can::bus::{Bus, BusError, BusEvent, BusRx, FrameId};
use imcd::can::socketcan::{SocketCanBus, SocketCanConfig};
use imcd::can::RxFilter;
use imcd::offline::monitor::Monitor;

/// Exit code when the interface cannot be opened (sysexits EX_UNAVAILABLE).
const EXIT_UNAVAILABLE: i32 = 69;

/// The status rate: IMCD_STATUS is sent every 100 ms.
const REFRESH: Duration = Duration::from_millis(100);

/// Arguments of `imcctl monitor`.
#[derive(clap::Args)]
#[command(
    after_help = "Read-only: opens the interface and never sends. Validity is judged as the \
bus layer does (CRC, length, range, alive counter, stale after 3 DBC cycle times)."
)]
pub struct Args {
    /// The CAN interface (e.g. can0, vcan0).
    pub iface: String,
    #[arg(long, help = crate::files::DBC_HELP)]
    pub dbc: Option<PathBuf>,
    /// Print one snapshot once a status frame and a frame of each consumed message arrived
    /// (or at the timeout), and exit.
    #[arg(long)]
    pub once: bool,
    /// With --once: how long to wait for the frames, seconds.
    #[arg(long, default_value_t = 2.0, value_name = "SECS")]
    pub timeout: f64,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Runs `imcctl monitor`; returns the exit code.
pub fn run(args: Args) -> anyhow::Result<i32> {
    if !(args.timeout.is_finite() && args.timeout > 0.0 && args.timeout < 1e6) {
        anyhow::bail!(
            "--timeout {}: give a positive number of seconds",
            args.timeout
        );
    }
    let (dbc, path) = crate::files::load_dbc(args.dbc.as_deref())?;
    let mut monitor = Monitor::new(&dbc).with_context(|| format!("{}", path.display()))?;
    let ids = dbc
        .messages()
        .iter()
        .map(|m| {
            if m.is_extended() {
                FrameId::extended(m.id())
            } else {
                FrameId::standard(m.id())
            }
        })
        .collect();
    let bus =
        match SocketCanBus::open(SocketCanConfig::new(&args.iface).with_filter(RxFilter::Ids(ids)))
        {
            Ok(b) => b,
            Err(e) => {
                eprintln!("imcctl monitor: {e}");
                return Ok(EXIT_UNAVAILABLE);
            }
        };
    // Read-only: the sending half is dropped unused.
    let (_, mut rx) = bus.split();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async {
        if args.once {
            once(&mut rx, &mut monitor, Duration::from_secs_f64(args.timeout)).await
        } else {
            live(&mut rx, &mut monitor).await
        }
    })
}

/// Takes one receiver event into the monitor; errors end the run.
fn take(ev: Result<BusEvent, BusError>, monitor: &mut Monitor) -> anyhow::Result<()> {
    if let BusEvent::Frame(r) = ev? {
        monitor.observe(&r);
    }
    Ok(())
}

async fn once<R: BusRx>(
    rx: &mut R,
    monitor: &mut Monitor,
    timeout: Duration,
) -> anyhow::Result<i32> {
    let deadline = Instant::now() + timeout;
    while !monitor.complete() {
        let left = deadline.saturating_duration_since(Instant::now());
        match tokio::time::timeout(left, rx.recv()).await {
            Ok(ev) => take(ev, monitor)?,
            Err(_) => break,
        }
    }
    if monitor.frames_seen() == 0 {
        eprintln!(
            "imcctl monitor: no frame of the DBC's messages arrived within {:.1} s",
            timeout.as_secs_f64()
        );
        return Ok(1);
    }
    print!("{}", monitor.render(now_ns()));
    std::io::stdout().flush().context("writing the snapshot")?;
    Ok(0)
}

async fn live<R: BusRx>(rx: &mut R, monitor: &mut Monitor) -> anyhow::Result<i32> {
    let tty = std::io::stdout().is_terminal();
    let mut tick = tokio::time::interval(REFRESH);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut first = true;
    loop {
        tokio::select! {
            ev = rx.recv() => take(ev, monitor)?,
            _ = tick.tick() => {
                let text = monitor.render(now_ns());
                let mut out = std::io::stdout().lock();
                if tty {
                    // Home and clear, then the snapshot: a redraw in place.
                    write!(out, "\x1b[H\x1b[2J{text}")?;
                } else {
                    if !first {
                        writeln!(out)?;
                    }
                    write!(out, "{text}")?;
                }
                out.flush()?;
                first = false;
            }
        }
    }
}
