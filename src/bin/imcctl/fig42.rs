//! `imcctl fig42`: the thesis's Fig 4.2 in one command: the design simulated as 1-DOF and as
//! 2-DOF on the thesis scenario (unit set-point step, unit input disturbance at 45 s), both
//! drawn on shared axes.

use std::path::PathBuf;

use imcd::imc::simulate::{simulate, Scenario};
use imcd::imc::{Design, Structure};
use imcd::offline::plot::plot_traces;
use imcd::offline::Trace;

use super::args::DesignArgs;

/// Arguments of `imcctl fig42`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    design: DesignArgs,
    /// Length of the runs, s (300 shows how long the 1-DOF loop rings).
    #[arg(long, default_value_t = 90.0)]
    duration: f64,
    /// Output PNG.
    #[arg(long, short, default_value = "fig42.png")]
    out: PathBuf,
}

/// Runs `imcctl fig42`.
pub fn run(args: Args) -> anyhow::Result<i32> {
    let base = args.design.spec()?;
    let sc = Scenario {
        duration_s: args.duration,
        ..Scenario::default()
    };
    let mut traces = Vec::new();
    for (structure, label) in [(Structure::OneDof, "1-DOF"), (Structure::TwoDof, "2-DOF")] {
        let spec = imcd::imc::DesignSpec {
            structure,
            ..base.clone()
        };
        let (out, figs) = simulate(&Design::new(&spec)?, &sc)?;
        println!(
            "{label}: IAE {:.3} m, disturbance peak {:.3} m/s, recovery (2 %) {}",
            figs.iae,
            figs.disturbance_peak_mps,
            figs.recovery_time_s
                .map_or("not within the run".into(), |t| format!("{t:.2} s"))
        );
        traces.push(Trace::from_sim(&out, label));
    }
    let title = format!(
        "Fig 4.2: {} model, lambda {} s, lambda_d {} s, {} plant",
        base.model,
        base.lambda,
        base.lambda_d,
        base.plant_label()
    );
    plot_traces(&traces, &args.out, &title, (1200, 800))?;
    println!("wrote {}", args.out.display());
    Ok(0)
}
