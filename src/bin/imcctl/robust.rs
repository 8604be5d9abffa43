//! `imcctl robust`: the design (made on its nominal model) swept over an uncertainty set of
//! the plant in the loop; a table per corner and the worst case, or JSON.

use imcd::imc::robust::{sweep, UncertaintySet};
use imcd::imc::Design;

use super::args::{BadInput, DesignArgs};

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
}

/// Runs `imcctl robust`: exit 0 when every point of the set is stable, 2 (with UNSTABLE and
/// the points named) when one is not.
pub fn run(args: Args) -> anyhow::Result<i32> {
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
