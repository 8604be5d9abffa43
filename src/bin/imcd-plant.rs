//! `imcd-plant`: the vehicle emulator node. Arguments and wiring only; the node, its loop
//! and its clock live in `imcd::plant`.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;

use anyhow::{anyhow, Context};
use clap::Parser;
use imcd::can::bus::FrameId;
use imcd::can::socketcan::{SocketCanBus, SocketCanConfig};
use imcd::can::{Bus, Dbc, RxFilter};
use imcd::plant::csv_log::CsvLog;
use imcd::plant::realtime::{install_stop_signals, MonotonicClock};
use imcd::plant::runner::{forward_rx, run, ChannelInbox, DeadlineClock};
use imcd::plant::{PlantNode, Scenario};
use tracing::info;

/// The imcd vehicle emulator: plant model, driver script, disturbances and bus faults on a
/// CAN interface, in real time.
#[derive(Parser, Debug)]
#[command(name = "imcd-plant", version)]
struct Args {
    /// Scenario file (TOML, see scenarios/README.md).
    #[arg(long)]
    scenario: PathBuf,
    /// CAN interface.
    #[arg(long, default_value = "vcan0")]
    interface: String,
    /// The bus contract (DBC).
    #[arg(long, default_value = "dbc/imcd.dbc")]
    dbc: PathBuf,
    /// Write one CSV row per sensor output time (plant state, effort, disturbances).
    #[arg(long)]
    log_csv: Option<PathBuf>,
    /// Check the scenario and the DBC, say so and exit, without opening the bus.
    #[arg(long)]
    check: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match wire(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("imcd-plant: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn wire(args: Args) -> anyhow::Result<()> {
    let scenario = Scenario::from_file(&args.scenario)?;
    let dbc = Dbc::from_file(&args.dbc).map_err(|e| anyhow!("{}", e.in_file(&args.dbc)))?;
    let mut node = PlantNode::new(&scenario, &dbc)?;
    if args.check {
        println!(
            "{}: ok ({} s, {} driver events, {} disturbances, {} faults)",
            args.scenario.display(),
            scenario.duration_s,
            scenario.driver.len(),
            scenario.disturbances.len(),
            scenario.faults.len()
        );
        return Ok(());
    }
    let (id, ext) = node.actuator_id();
    let fid = if ext {
        FrameId::extended(id)
    } else {
        FrameId::standard(id)
    };
    let bus = SocketCanBus::open(
        SocketCanConfig::new(&args.interface).with_filter(RxFilter::Ids(vec![fid])),
    )?;
    let (tx, rx) = bus.split();
    let mut csv = match &args.log_csv {
        Some(p) => Some(
            CsvLog::new(BufWriter::new(
                File::create(p).with_context(|| format!("{}", p.display()))?,
            ))
            .with_context(|| format!("{}", p.display()))?,
        ),
        None => None,
    };
    let stop = install_stop_signals().context("installing SIGINT/SIGTERM handlers")?;

    let mut clock = MonotonicClock::start();
    let rx_clock = clock;
    let (to_loop, from_rx) = mpsc::channel();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the receive runtime")?;
    std::thread::Builder::new()
        .name("imcd-plant-rx".into())
        .spawn(move || runtime.block_on(forward_rx(rx, to_loop, move || rx_clock.now_ns())))
        .context("starting the receive thread")?;

    info!(
        scenario = %args.scenario.display(),
        description = %scenario.description,
        interface = %args.interface,
        duration_s = scenario.duration_s,
        "imcd-plant running"
    );
    let mut csv_error = None;
    let summary = run(
        &mut node,
        &tx,
        &mut ChannelInbox(from_rx),
        &mut clock,
        stop,
        &mut |s| {
            if let (Some(log), None) = (csv.as_mut(), csv_error.as_ref()) {
                if let Err(e) = log.write(s) {
                    csv_error = Some(e);
                }
            }
        },
    );
    if let Some(log) = csv.as_mut() {
        if csv_error.is_none() {
            csv_error = log.flush().err();
        }
    }
    let a = summary.node.actuator;
    info!(
        stopped_by_signal = summary.stopped,
        actuator_used = a.used,
        actuator_ignored = a.crc + a.dlc + a.range + a.counter_repeat,
        actuator_timeouts = a.timeouts,
        sent = ?summary.node.sent,
        faults = ?summary.node.faults,
        send_dropped = summary.send_dropped,
        send_failed = summary.send_failed,
        late_wakeups = summary.late_wakeups,
        worst_lateness_us = summary.worst_lateness_ns / 1000,
        "imcd-plant done"
    );
    if let (Some(e), Some(p)) = (csv_error, &args.log_csv) {
        return Err(anyhow!("{}: {e}", p.display()));
    }
    Ok(())
}
