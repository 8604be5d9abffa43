//! `imcctl design`: the plant, the reduced models, Q and Q_D, noise amplification and the
//! validation report (closed loop with the plant, continuous and discrete as the daemon runs
//! it, margins, simulated figures).

use imcd::imc::report::DesignReport;
use imcd::imc::validate::Allow;
use imcd::imc::{simulate::Scenario, Design};

use super::args::DesignArgs;

/// Arguments of `imcctl design`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    design: DesignArgs,
    /// Accept a noise amplification above the thesis's limit of 20 (as the daemon's
    /// `control.allow_high_noise = true`, which a `--config` file may also set).
    #[arg(long = "allow-high-noise")]
    allow_high_noise: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `imcctl design`. Exits 0 for a design the daemon would run and 2 for one it refuses
/// (unstable as it runs, or too noisy unless allowed), so scripts cannot miss the verdict.
pub fn run(args: Args) -> anyhow::Result<i32> {
    let (spec, config_allows) = args.design.spec_and_acceptance()?;
    let design = Design::new(&spec)?;
    let report = DesignReport::new(&design, &Scenario::default())?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    let allow = Allow {
        unstable: false,
        high_noise: args.allow_high_noise || config_allows,
    };
    Ok(match report.validation.refusal(allow) {
        None => 0,
        Some(reason) => {
            if report.validation.stable {
                eprintln!("imcctl: design refused: {reason} (pass --allow-high-noise to accept)");
            } else {
                eprintln!("imcctl: design refused: {reason}");
            }
            2
        }
    })
}
