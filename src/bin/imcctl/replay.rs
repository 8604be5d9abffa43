//! `imcctl replay LOG`: a candump log through the daemon's control loop, offline.

use std::io::{BufReader, BufWriter};
use std::path::PathBuf;

use anyhow::Context;
use imcd::can::LogWriter;
use imcd::daemon::config::{self, Overrides};
use imcd::daemon::control_loop::ControlLoop;
use imcd::daemon::setup;
use imcd::offline::replay::{replay, TickSource};

/// Arguments of `imcctl replay`.
#[derive(clap::Args)]
pub struct Args {
    /// The candump -l log to replay.
    log: PathBuf,
    /// The daemon configuration the log was recorded with (default: /etc/imcd/imcd.toml when
    /// installed in /usr/bin, PREFIX/etc/imcd/imcd.toml when installed as PREFIX/bin/imcctl,
    /// else the source tree's systemd/imcd.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The DBC; replaces bus.dbc_path (default: PREFIX/share/imcd/imcd.dbc when installed as
    /// PREFIX/bin/imcctl, else the source tree's dbc/imcd.dbc, else /usr/share/imcd/imcd.dbc).
    #[arg(long)]
    dbc: Option<PathBuf>,
    /// Write the replayed commands here as a candump log.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Tick at the recorded commands (recorded) or at the loop rate (rate).
    #[arg(long, default_value = "recorded", value_parser = parse_ticks)]
    ticks: TickSource,
    /// Largest accepted difference per command signal, in its unit (% for throttle/brake).
    #[arg(long, default_value_t = 0.011)]
    tolerance: f64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    #[arg(long, help = crate::cut_log::STRICT_HELP)]
    strict: bool,
}

fn parse_ticks(s: &str) -> Result<TickSource, String> {
    match s {
        "recorded" => Ok(TickSource::Recorded),
        "rate" => Ok(TickSource::Rate),
        _ => Err(format!(
            "unknown tick source '{s}' (expected one of: recorded rate)"
        )),
    }
}

/// Runs `imcctl replay`; exits 2 when the replayed commands differ from the recorded ones.
pub fn run(args: Args) -> anyhow::Result<i32> {
    let (config_path, default_note) = crate::files::config_path(args.config.as_deref());
    let cfg =
        config::load(&config_path, &Overrides::default()).map_err(|e| match &default_note {
            Some(note) => anyhow::anyhow!("{e} ({note})"),
            None => e.into(),
        })?;
    let prepared = setup::prepare(&cfg)?;
    let (dbc, dbc_path) = crate::files::load_dbc(args.dbc.as_deref())?;
    let lp = ControlLoop::new(&dbc, &prepared.structures, &prepared.setup)
        .with_context(|| format!("DBC {}", dbc_path.display()))?;
    let log = std::fs::File::open(&args.log)
        .with_context(|| format!("cannot open {}", args.log.display()))?;
    let sink: Box<dyn std::io::Write> = match &args.out {
        Some(p) => Box::new(BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None => Box::new(std::io::sink()),
    };
    let mut out = LogWriter::new(sink);
    let rep = replay(
        BufReader::new(log),
        lp,
        &dbc,
        &cfg.bus.messages.actuator,
        cfg.run_loop.period_ns(),
        args.ticks,
        args.tolerance,
        &mut out,
    )
    .with_context(|| args.log.display().to_string())?;
    crate::cut_log::check("replay", &args.log, rep.truncated.as_deref(), args.strict)?;
    if args.ticks == TickSource::Recorded && rep.compared == 0 {
        anyhow::bail!(
            "{}: no recorded {} frames to compare with; use --ticks rate",
            args.log.display(),
            cfg.bus.messages.actuator
        );
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        println!(
            "replayed {} frames, {} ticks, compared {} recorded commands",
            rep.frames_read, rep.ticks, rep.compared
        );
        for d in &rep.diffs {
            println!(
                "  {:<14} max |replayed - recorded| = {}",
                d.signal, d.max_abs_error
            );
        }
        match &rep.first_divergence {
            None => println!("match: every command within {}", rep.tolerance),
            Some(d) => println!(
                "DIVERGED at {} of {} ticks; first at tick {} (t = {:.6} s): {} recorded {} replayed {}",
                rep.diverged_ticks, rep.compared, d.tick, d.t_s, d.signal, d.recorded, d.replayed
            ),
        }
        if rep.ended_with_safe_command {
            println!("the log ends with imcd's shutdown frame (the safe command after SIGTERM): not a tick, not compared");
        }
        if let Some(p) = &args.out {
            println!("wrote {}", p.display());
        }
    }
    Ok(if rep.matches() { 0 } else { 2 })
}
