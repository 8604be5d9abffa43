//! `imcctl robust`: the design (made on its nominal model) swept over an uncertainty set of
//! the plant in the loop; a table per corner and the worst case, or JSON.

use imcd::imc::robust::{sweep, UncertaintySet};
use imcd::imc::Design;
use imcd::offline::realistic;
use imcd::offline::realistic_sweep::{self, Grid};

use super::args::{BadInput, DesignArgs};
use super::sim_realistic::parse_surface;

/// The words of a list separated by spaces or commas.
fn words(text: &str) -> impl Iterator<Item = &str> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
}

/// Arguments of `imcctl robust`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    design: DesignArgs,
    /// DC gain uncertainty, +- percent (0 up to below 100).
    #[arg(
        long = "gain",
        value_name = "PCT",
        allow_hyphen_values = true,
        default_value_t = 20.0
    )]
    gain_pct: f64,
    /// Natural frequency uncertainty of the lightly damped pair, +- percent (0 up to below 100).
    #[arg(
        long = "freq",
        value_name = "PCT",
        allow_hyphen_values = true,
        default_value_t = 20.0
    )]
    freq_pct: f64,
    /// Damping uncertainty of the pair: x(1 + PCT/100)^(+-1); 100 is x0.5..x2.
    #[arg(
        long = "damping",
        value_name = "PCT",
        allow_hyphen_values = true,
        default_value_t = 100.0
    )]
    damping_pct: f64,
    /// Largest transport delay, loop periods (the sweep takes 0 and N).
    #[arg(long = "delay-samples", value_name = "N", default_value_t = 2)]
    delay_samples: usize,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Sweep plant/'s realistic vehicle over operating points instead of the LTI set: speed
    /// 5, 10, 20, 30, 40 m/s x grade -6, 0, +6 % x mass -20, 0, +20 % x road dry asphalt,
    /// wet asphalt, ice (135 points); each runs `imcctl sim --plant realistic` at the point
    /// with a +1 m/s set point at 0 s, a unit input load at 45 s, 90 s, one sample of delay
    /// and the daemon's envelope clamp. Exit 2 naming the failing points (DIVERGED,
    /// WHEELSPIN, STOPPED, NOT SETTLED); points the road cannot carry are INFEASIBLE and
    /// left out of the verdict. --speeds, --grades, --masses and --roads replace an axis.
    #[arg(long, conflicts_with_all = ["gain_pct", "freq_pct", "damping_pct", "delay_samples"])]
    realistic: bool,
    /// --realistic: the engaged speeds, m/s (numbers separated by spaces or commas).
    #[arg(long, value_name = "LIST", requires = "realistic")]
    speeds: Option<String>,
    /// --realistic: the steady grades, percent.
    #[arg(
        long,
        value_name = "LIST",
        requires = "realistic",
        allow_hyphen_values = true
    )]
    grades: Option<String>,
    /// --realistic: the mass changes, percent.
    #[arg(
        long,
        value_name = "LIST",
        requires = "realistic",
        allow_hyphen_values = true
    )]
    masses: Option<String>,
    /// --realistic: the roads (dry, wet, dry-concrete, snow, ice).
    #[arg(long, value_name = "LIST", requires = "realistic")]
    roads: Option<String>,
    /// --realistic: worker threads (the result does not depend on it).
    #[arg(long, default_value_t = 2, requires = "realistic")]
    threads: usize,
}

/// Runs `imcctl robust`: exit 0 when every point of the set is stable, 2 (with UNSTABLE and
/// the points named) when one is not.
pub fn run(args: Args) -> anyhow::Result<i32> {
    if args.realistic {
        return run_realistic(&args);
    }
    let set = UncertaintySet {
        gain_pct: args.gain_pct,
        freq_pct: args.freq_pct,
        damping_pct: args.damping_pct,
        delay_samples: args.delay_samples,
    };
    set.check().map_err(|e| BadInput(e.to_string()))?;
    let spec = args.design.spec()?;
    let design = Design::new(&spec)?;
    let report = sweep(&design, &set)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "design: {} {} lambda={} lambda_d={} model={} plant={} rate={} Hz",
            spec.structure,
            spec.qd_rule,
            spec.lambda,
            spec.lambda_d,
            spec.model,
            spec.plant_label(),
            spec.rate_hz
        );
        print!("{report}");
    }
    if report.all_stable {
        Ok(0)
    } else {
        eprintln!("imcctl: robust: {}", report.verdict());
        Ok(2)
    }
}

/// `imcctl robust --realistic`: the operating-point sweep on the realistic vehicle.
fn run_realistic(args: &Args) -> anyhow::Result<i32> {
    let spec = args.design.spec()?;
    let design = Design::new(&spec)?;
    let vehicle = realistic::default_vehicle()?;
    let mut grid = Grid::default();
    let numbers = |flag: &str, text: &str, ok: &dyn Fn(f64) -> bool| -> anyhow::Result<Vec<f64>> {
        let v = words(text)
            .map(|t| match t.parse::<f64>() {
                Ok(x) if ok(x) => Ok(x),
                _ => Err(BadInput(format!("{flag}: '{t}' is not a number in range"))),
            })
            .collect::<Result<Vec<_>, _>>()?;
        if v.is_empty() {
            return Err(BadInput(format!("{flag}: give at least one value")).into());
        }
        Ok(v)
    };
    if let Some(t) = &args.speeds {
        grid.speeds_mps = numbers("--speeds", t, &|x| x > 0.0 && x <= 70.0)?;
    }
    if let Some(t) = &args.grades {
        grid.grades_pct = numbers("--grades", t, &|x| x.abs() <= 30.0)?;
    }
    if let Some(t) = &args.masses {
        grid.masses_pct = numbers("--masses", t, &|x| x > -90.0 && x <= 200.0)?;
    }
    if let Some(t) = &args.roads {
        grid.surfaces = words(t)
            .map(|w| parse_surface(w).map_err(BadInput))
            .collect::<Result<Vec<_>, _>>()?;
        if grid.surfaces.is_empty() {
            return Err(BadInput("--roads: give at least one road".into()).into());
        }
    }
    if args.threads == 0 {
        return Err(BadInput("--threads must be at least 1".into()).into());
    }
    let report = realistic_sweep::sweep(&design, &vehicle, &grid, args.threads)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "design: {}; plant: realistic (default vehicle, shaped for eq 4.9 at 20 m/s)",
            spec.one_line()
        );
        print!("{report}");
    }
    if report.all_ok {
        Ok(0)
    } else {
        eprintln!("imcctl: robust --realistic: {}", report.verdict());
        Ok(2)
    }
}
