//! `imcctl compare A.log B.log`: the commands of two recorded runs side by side (a HIL replay
//! against the original recording), matched by time from each log's first sensor frame.

use std::path::PathBuf;

use imcd::offline::compare::compare_commands;
use imcd::offline::log_trace::{load_log, LogNames};

/// Arguments of `imcctl compare`.
#[derive(clap::Args)]
pub struct Args {
    /// The reference run (candump -l log).
    a: PathBuf,
    /// The run to compare with it.
    b: PathBuf,
    #[arg(long, help = crate::files::DBC_HELP)]
    dbc: Option<PathBuf>,
    #[arg(long, help = crate::cut_log::STRICT_HELP)]
    strict: bool,
    /// Largest accepted command difference, plant units (0.001 = 0.01 % throttle/brake).
    #[arg(long, default_value_t = 0.05)]
    tolerance: f64,
    /// Throttle/brake percent per unit of effort.
    #[arg(long, default_value_t = 10.0)]
    pct_per_unit: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `imcctl compare`; exits 2 when some command differs by more than the tolerance.
pub fn run(args: Args) -> anyhow::Result<i32> {
    let (dbc, _) = crate::files::load_dbc(args.dbc.as_deref())?;
    let names = LogNames::default();
    let load = |p: &std::path::Path| -> anyhow::Result<_> {
        let (trace, facts) = load_log(p, &dbc, &names, args.pct_per_unit)?;
        let cut = facts.truncated.as_ref().map(ToString::to_string);
        crate::cut_log::check("compare", p, cut.as_deref(), args.strict)?;
        Ok(trace)
    };
    let (a, b) = (load(&args.a)?, load(&args.b)?);
    if a.is_empty() || b.is_empty() {
        anyhow::bail!(
            "{}: no VEHICLE_DYNAMICS frames to compare by",
            if a.is_empty() {
                args.a.display()
            } else {
                args.b.display()
            }
        );
    }
    let d = compare_commands(&a, &b, 0.005, args.tolerance);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&d)?);
    } else {
        println!(
            "compared {} samples: max |u_a - u_b| = {:.4} plant units at {:.2} s, RMS {:.4}; {} samples beyond {}",
            d.samples, d.max_abs_error, d.at_s, d.rms_error, d.over_tolerance, args.tolerance
        );
    }
    Ok(if d.over_tolerance == 0 && d.samples > 0 {
        0
    } else {
        2
    })
}
