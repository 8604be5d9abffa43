//! `imcctl tune`: the search over lambda, lambda_d, the Q_D order and the cancel choice for
//! the designs meeting the constraints; the Pareto front of noise gain against load IAE as a
//! table (or JSON, or a PNG) and the design the objective picks.

use std::path::PathBuf;

use imcd::imc::robust::UncertaintySet;
use imcd::imc::tune::{tune, Constraints, Grid, Objective, TuneReport};
use imcd::offline::tune_plot::plot_front;

use super::args::{BadInput, DesignArgs, QdOrderArg};

/// Arguments of `imcctl tune`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    design: DesignArgs,
    /// Largest noise amplification max|Q Q_D(jw)|/|Q Q_D(0)| (the thesis's limit is 20).
    #[arg(
        long = "max-noise-amplification",
        default_value_t = 20.0,
        allow_hyphen_values = true
    )]
    max_noise_amplification: f64,
    /// Largest absolute noise gain max|Q Q_D(jw)|, command units per m/s of speed noise
    /// (default: no limit; README "Recommended design" derives 4 from the shipped bus and
    /// envelope).
    #[arg(long = "max-noise-gain", allow_hyphen_values = true)]
    max_noise_gain: Option<f64>,
    /// Smallest phase margin, deg (nominal plant).
    #[arg(
        long = "min-phase-margin",
        value_name = "DEG",
        default_value_t = 45.0,
        allow_hyphen_values = true
    )]
    min_phase_margin_deg: f64,
    /// Smallest upper gain margin, dB (nominal plant; no phase crossover counts as met).
    #[arg(
        long = "min-gain-margin-db",
        value_name = "DB",
        default_value_t = 6.0,
        allow_hyphen_values = true
    )]
    min_gain_margin_db: f64,
    /// Keep only designs stable at every point of `imcctl robust`'s default set (gain +-20 %,
    /// pair frequency +-20 %, damping x0.5..x2, 0..2 samples of delay).
    #[arg(long)]
    robust: bool,
    /// Which front point to name: load-iae (lowest IAE after the load), recovery (fastest
    /// recovery) or weighted (lowest IAE/IAE_min + noise/noise_min over the front).
    #[arg(long, default_value = "load-iae")]
    objective: Objective,
    /// Smallest lambda and lambda_d of the grid, s.
    #[arg(long = "lambda-min", value_name = "S", default_value_t = 0.25)]
    lambda_min_s: f64,
    /// Largest lambda and lambda_d of the grid, s.
    #[arg(long = "lambda-max", value_name = "S", default_value_t = 4.0)]
    lambda_max_s: f64,
    /// Log-spaced values per lambda axis.
    #[arg(long = "grid-points", value_name = "N", default_value_t = 9)]
    grid_points: usize,
    /// Q_D orders to try, e.g. "1 2 3 4 5".
    #[arg(long = "qd-orders", value_name = "LIST", default_value = "1 2 3 4 5")]
    qd_orders: String,
    /// Skip the refinement pass around the grid's front.
    #[arg(long = "no-refine")]
    no_refine: bool,
    /// Draw the front as a PNG.
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// Runs `imcctl tune`: exit 0 with a front, 2 when no design meets the constraints.
pub fn run(args: Args) -> anyhow::Result<i32> {
    let qd_orders = args
        .qd_orders
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse::<usize>()
                .map_err(|_| BadInput(format!("--qd-orders: '{t}' is not an order")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let constraints = Constraints {
        max_noise_amplification: args.max_noise_amplification,
        max_noise_gain: args.max_noise_gain,
        min_phase_margin_deg: args.min_phase_margin_deg,
        min_gain_margin_db: args.min_gain_margin_db,
        robust: args.robust.then(UncertaintySet::default),
    };
    let d = &args.design;
    let fixed_qd_order = match d.qd_order {
        None => None,
        Some(QdOrderArg(Some(n))) => Some(n),
        Some(QdOrderArg(None)) => return Err(BadInput(
            "--qd-order auto: the tuner searches whole orders (--qd-orders); fix one with a number"
                .into(),
        )
        .into()),
    };
    let grid = Grid {
        range_s: (args.lambda_min_s, args.lambda_max_s),
        points: args.grid_points,
        qd_orders,
        refine: !args.no_refine,
        fixed_lambda_s: d.lambda,
        fixed_lambda_d_s: d.lambda_d,
        fixed_qd_order,
        fixed_cancel: d.cancel,
    };
    constraints
        .check()
        .and_then(|()| grid.check())
        .map_err(|e| BadInput(e.to_string()))?;
    let base = d.spec()?;
    let report = tune(&base, &constraints, &grid, args.objective)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    let Some(pick) = report.pick.map(|i| &report.front[i]) else {
        eprintln!(
            "imcctl: tune: no design meets the constraints (noise amplification <= {}{}, phase margin >= {} deg, gain margin >= {} dB{}) among {} judged",
            constraints.max_noise_amplification,
            noise_gain_words(constraints.max_noise_gain),
            constraints.min_phase_margin_deg,
            constraints.min_gain_margin_db,
            if args.robust { ", robust" } else { "" },
            report.counts.judged
        );
        return Ok(2);
    };
    if let Some(path) = &args.plot {
        plot_front(&report, path, (1200, 800))?;
        if !args.json {
            println!("wrote {}", path.display());
        }
    }
    if !args.json {
        println!("pick ({}): {}", report.objective, pick.flags());
    }
    Ok(0)
}

/// ", noise gain <= G" when the absolute limit is set.
fn noise_gain_words(g: Option<f64>) -> String {
    g.map_or(String::new(), |g| format!(", noise gain <= {g}"))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

fn print_table(r: &TuneReport) {
    let c = &r.constraints;
    let s = &r.base;
    println!(
        "tune: {} plant={} model={} rate={} Hz; constraints: noise amplification <= {}{}, phase margin >= {} deg, gain margin >= {} dB (or none){}",
        s.structure,
        s.plant_label(),
        s.model,
        s.rate_hz,
        c.max_noise_amplification,
        noise_gain_words(c.max_noise_gain),
        c.min_phase_margin_deg,
        c.min_gain_margin_db,
        if c.robust.is_some() {
            ", stable over the default uncertainty set"
        } else {
            ""
        }
    );
    let l: Vec<String> = r.grid_lambdas_s.iter().map(|v| v.to_string()).collect();
    println!(
        "grid: lambda, lambda_d in {{{}}} s, Q_D order in {:?}, cancel all|slowest{}",
        l.join(", "),
        r.grid.qd_orders,
        if r.grid.refine {
            "; refined: half-step neighbours of each grid front point"
        } else {
            ""
        }
    );
    let n = &r.counts;
    println!(
        "judged {} ({} by refinement): {} not designable, {} unstable, {} too noisy, {} short of a margin, {} nominally feasible{}",
        n.judged,
        n.refined,
        n.not_designable,
        n.unstable,
        n.too_noisy,
        n.short_of_margin,
        n.nominal_feasible,
        if c.robust.is_some() {
            format!(
                "; {} swept over the set, {} of them unstable somewhere",
                n.robust_swept, n.robust_unstable
            )
        } else {
            String::new()
        }
    );
    println!(
        "front ({} points, by noise gain); objective {}: {}",
        r.front.len(),
        r.objective,
        r.objective_rule
    );
    if r.front.is_empty() {
        return;
    }
    println!(
        "  {:>7} {:>8} {:>4} {:>7} {:>7} {:>7} {:>9} {:>9} {:>7} {:>7} {:>7}",
        "lambda",
        "lambda_d",
        "Q_D",
        "cancel",
        "noise",
        "ampl",
        "IAE_load",
        "recovery",
        "PM",
        "GM",
        "u_peak"
    );
    println!(
        "  {:>7} {:>8} {:>4} {:>7} {:>7} {:>7} {:>9} {:>9} {:>7} {:>7} {:>7}",
        "s", "s", "n", "", "gain", "", "m", "s", "deg", "dB", ""
    );
    for (i, p) in r.front.iter().enumerate() {
        let two = p.qd_order.is_some();
        println!(
            "{} {:>7} {:>8} {:>4} {:>7} {:>7.3} {:>7.2} {:>9.4} {:>9} {:>7.2} {:>7} {:>7.3}{}",
            if r.pick == Some(i) { '*' } else { ' ' },
            p.lambda_s,
            if two {
                p.lambda_d_s.to_string()
            } else {
                "-".into()
            },
            p.qd_order.map_or("-".into(), |n| n.to_string()),
            if two {
                p.cancel.to_string()
            } else {
                "-".into()
            },
            p.noise_gain_peak,
            p.noise_amplification,
            p.iae_after_load,
            opt(p.recovery_time_s, 2),
            p.phase_margin_deg.unwrap_or(f64::NAN),
            opt(p.gain_margin_db, 2),
            p.u_peak,
            if p.refined { " (refined)" } else { "" }
        );
    }
}
