//! `imcd-plant`: the vehicle emulator node. Arguments and wiring only; the node, its loop
//! and its clock live in `imcd::plant`.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::mpsc;

use anyhow::{anyhow, Context};
use clap::Parser;
use imcd::can::bus::FrameId;
use imcd::can::socketcan::{SocketCanBus, SocketCanConfig};
use imcd::can::{Bus, Dbc, RxFilter};
use imcd::daemon::files;
use imcd::plant::csv_log::CsvLog;
use imcd::plant::realtime::{install_stop_signals, MonotonicClock};
use imcd::plant::runner::{forward_rx, run, ChannelInbox, DeadlineClock};
use imcd::plant::scenario::CruiseStructure;
use imcd::plant::{PlantNode, Scenario};
use tracing::info;

/// The imcd vehicle emulator: plant model, driver script, disturbances and bus faults on a
/// CAN interface, in real time.
#[derive(Parser, Debug)]
#[command(name = "imcd-plant", version)]
struct Args {
    /// Scenario file (TOML, see scenarios/README.md).
    #[arg(long, required_unless_present = "generate_docs")]
    scenario: Option<PathBuf>,
    /// CAN interface.
    #[arg(long, default_value = "vcan0")]
    interface: String,
    /// The bus contract (DBC) (default: PREFIX/share/imcd/imcd.dbc when installed as
    /// PREFIX/bin/imcd-plant, else the source tree's dbc/imcd.dbc, else
    /// /usr/share/imcd/imcd.dbc).
    #[arg(long)]
    dbc: Option<PathBuf>,
    /// The controller structure the driver interface asks for in CRUISE_CMD.STRUCTURE, 1dof or
    /// 2dof, until an engage event names another (replaces the scenario's `[cruise]
    /// structure`). imcd engages with the structure each engage request names.
    #[arg(long)]
    structure: Option<CruiseStructure>,
    /// Write one CSV row per sensor output time (plant state, effort, disturbances).
    #[arg(long)]
    log_csv: Option<PathBuf>,
    /// Check the scenario and the DBC, say so and exit, without opening the bus.
    #[arg(long)]
    check: bool,
    /// Write the man page and shell completions into DIR and exit (for scripts/package).
    #[arg(long, value_name = "DIR", hide = true, exclusive = true)]
    generate_docs: Option<PathBuf>,
}

#[path = "support/docs.rs"]
mod docs;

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

/// The flag's DBC, or the default one (`imcd::daemon::files`); errors name the file once.
fn load_dbc(flag: Option<&Path>) -> anyhow::Result<Dbc> {
    match flag {
        Some(p) => Ok(Dbc::from_file(p)?),
        None => {
            let d = files::defaults();
            Dbc::from_file(&d.dbc)
                .map_err(|e| anyhow!("{e} (the default DBC, {}; choose one with --dbc)", d.origin))
        }
    }
}

fn wire(args: Args) -> anyhow::Result<()> {
    if let Some(dir) = &args.generate_docs {
        return docs::generate(<Args as clap::CommandFactory>::command(), dir);
    }
    let scenario_path = args.scenario.clone().context("--scenario is required")?;
    let mut scenario = Scenario::from_file(&scenario_path)?;
    if let Some(s) = args.structure {
        scenario.cruise.structure = s;
    }
    let dbc = load_dbc(args.dbc.as_deref())?;
    let mut node = PlantNode::new(&scenario, &dbc)?;
    if args.check {
        println!(
            "{}: ok ({} s, {} driver events, {} disturbances, {} faults; CRUISE_CMD.STRUCTURE {})",
            scenario_path.display(),
            scenario.duration_s,
            scenario.driver.len(),
            scenario.disturbances.len(),
            scenario.faults.len(),
            scenario.cruise.structure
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
        scenario = %scenario_path.display(),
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
