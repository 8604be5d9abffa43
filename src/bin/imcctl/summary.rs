//! `imcctl summary LOG... --scenario FILE`: the figures of closed-loop runs recorded on a bus.

use std::path::PathBuf;

use imcd::offline::log_trace::{load_log, LogNames};
use imcd::offline::summary::{summarise, Marks};
use imcd::plant::scenario::Scenario;

/// Arguments of `imcctl summary`.
#[derive(clap::Args)]
pub struct Args {
    /// candump -l logs of runs of the scenario.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// The emulator scenario the runs followed (for the step and disturbance times).
    #[arg(long)]
    scenario: PathBuf,
    /// Labels, one per log (default: the file names).
    #[arg(long = "label")]
    labels: Vec<String>,
    #[arg(long, help = crate::files::DBC_HELP)]
    dbc: Option<PathBuf>,
    #[arg(long, help = crate::cut_log::STRICT_HELP)]
    strict: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `imcctl summary`; exits 2 when a run never engaged.
pub fn run(args: Args) -> anyhow::Result<i32> {
    if !args.labels.is_empty() && args.labels.len() != args.logs.len() {
        anyhow::bail!("{} labels for {} logs", args.labels.len(), args.logs.len());
    }
    let sc = Scenario::from_file(&args.scenario)?;
    let marks = Marks::of(&sc).ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no set-speed change to measure a step from",
            args.scenario.display()
        )
    })?;
    let (dbc, _) = crate::files::load_dbc(args.dbc.as_deref())?;
    let ts = 1.0 / sc.timing.output_rate_hz;
    let mut out = Vec::new();
    let mut code = 0;
    for (k, p) in args.logs.iter().enumerate() {
        let label = args
            .labels
            .get(k)
            .cloned()
            .unwrap_or_else(|| p.display().to_string());
        let (tr, facts) = load_log(
            p,
            &dbc,
            &LogNames::default(),
            sc.actuator.throttle_pct_per_unit,
        )?;
        let cut = facts.truncated.as_ref().map(ToString::to_string);
        crate::cut_log::check("summary", p, cut.as_deref(), args.strict)?;
        match summarise(&label, &tr, &facts, &marks, ts, sc.duration_s) {
            Some(s) => out.push(s),
            None => {
                eprintln!(
                    "imcctl: {}: imcd was not engaged around the set-point step at {} s",
                    p.display(),
                    marks.step_s
                );
                code = 2;
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "scenario {}: set-point step at {} s{}",
            args.scenario.display(),
            marks.step_s,
            marks.disturbance.map_or(String::new(), |(t, s, k)| format!(
                ", {k:?} disturbance {s} at {t} s"
            ))
        );
        for s in &out {
            print!("{s}");
        }
    }
    Ok(code)
}
