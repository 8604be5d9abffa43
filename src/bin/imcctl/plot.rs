//! `imcctl plot`: one or more trace CSVs on shared axes as a PNG.

use std::path::PathBuf;

use imcd::offline::log_trace::{load_log, LogNames};
use imcd::offline::plot::plot_traces;
use imcd::offline::Trace;

/// Arguments of `imcctl plot`.
#[derive(clap::Args)]
pub struct Args {
    /// Trace CSV files (t,r,y,u,d) or candump -l logs of closed-loop runs, on the same axes.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    #[arg(long, help = crate::files::DBC_HELP)]
    dbc: Option<PathBuf>,
    #[arg(long, help = crate::cut_log::STRICT_HELP)]
    strict: bool,
    /// Throttle/brake percent per unit of effort, to draw a log's command as effort.
    #[arg(long, default_value_t = 10.0)]
    pct_per_unit: f64,
    /// Legend labels, one per input (default: the file names).
    #[arg(long = "label")]
    labels: Vec<String>,
    /// Output PNG.
    #[arg(long, short, default_value = "plot.png")]
    out: PathBuf,
    /// Title.
    #[arg(long, default_value = "IMC speed control: 1-DOF vs 2-DOF")]
    title: String,
    /// Image width, pixels.
    #[arg(long, default_value_t = 1200)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 800)]
    height: u32,
}

/// Runs `imcctl plot`.
pub fn run(args: Args) -> anyhow::Result<i32> {
    if !args.labels.is_empty() && args.labels.len() != args.inputs.len() {
        anyhow::bail!(
            "{} labels for {} inputs",
            args.labels.len(),
            args.inputs.len()
        );
    }
    let mut traces = Vec::new();
    let mut dbc = None;
    for (k, p) in args.inputs.iter().enumerate() {
        let mut t = if is_candump(p)? {
            let d = match dbc {
                Some(ref d) => d,
                None => dbc.insert(crate::files::load_dbc(args.dbc.as_deref())?.0),
            };
            let (trace, facts) = load_log(p, d, &LogNames::default(), args.pct_per_unit)?;
            let cut = facts.truncated.as_ref().map(ToString::to_string);
            crate::cut_log::check("plot", p, cut.as_deref(), args.strict)?;
            trace
        } else {
            Trace::load(p)?
        };
        if let Some(l) = args.labels.get(k) {
            t.label = l.clone();
        }
        traces.push(t);
    }
    plot_traces(&traces, &args.out, &args.title, (args.width, args.height))?;
    println!("wrote {}", args.out.display());
    Ok(0)
}

/// A candump log starts with `(<seconds>.<fraction>) `; a trace CSV with its header.
fn is_candump(p: &std::path::Path) -> anyhow::Result<bool> {
    use std::io::Read;
    let mut buf = [0u8; 1];
    let mut f = std::fs::File::open(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    let n = f
        .read(&mut buf)
        .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    Ok(n == 1 && buf[0] == b'(')
}
