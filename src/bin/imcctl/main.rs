//! `imcctl`: the offline tool. Design, simulate and plot IMC speed controllers; decode and
//! replay candump logs. Argument parsing and wiring only: the work is in the library.

use clap::{Parser, Subcommand};

mod args;
mod compare;
mod cut_log;
mod decode;
mod design;
mod fault_check;
mod fig42;
mod files;
mod monitor;
mod plot;
mod replay;
mod robust;
mod sim;
mod sim_realistic;
mod summary;
mod tune;

#[derive(Parser)]
#[command(
    name = "imcctl",
    version,
    about = "imcd offline tool: design, sim, plot, replay, decode, monitor"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Design Q and Q_D and validate the design with the plant in the loop.
    Design(design::Args),
    /// Simulate the closed loop and write a t,r,y,u,d CSV.
    Sim(sim::Args),
    /// Sweep the design over an uncertainty set of the plant (gain, the lightly damped pair's
    /// frequency and damping, delay): stability, margins, load IAE, recovery, noise per corner.
    Robust(robust::Args),
    /// Search lambda, lambda_d, the Q_D order and the cancel choice for the designs meeting
    /// noise and margin limits; print the Pareto front of noise gain against load IAE and
    /// the objective's pick.
    ///
    /// The grid: lambda and lambda_d each take --grid-points values (default 9) log-spaced
    /// over --lambda-min..--lambda-max (default 0.25..4 s, a step of sqrt 2), rounded to 3
    /// significant digits; Q_D orders --qd-orders (default 1..5; an order below Q_D's
    /// numerator degree is skipped as not designable); cancel all and slowest; a design flag
    /// (--lambda, --lambda-d, --qd-order, --cancel) fixes its axis. Default: 9 x 9 x 5 x 2 = 810
    /// tunings. Then one refinement pass (unless --no-refine): the 8 neighbours at half the
    /// grid step in log lambda and log lambda_d of every grid front point. Each is judged as
    /// `imcctl design` judges it (stability as the daemon runs it, nominal margins, the thesis
    /// scenario's IAE after the load); --robust also needs stability at every point of
    /// `imcctl robust`'s default set. Exit 2 when no design meets the constraints.
    #[command(verbatim_doc_comment)]
    Tune(tune::Args),
    /// The thesis's Fig 4.2 in one command: the design as 1-DOF and 2-DOF, simulated and plotted.
    Fig42(fig42::Args),
    /// Plot trace CSVs (y and r over time, u below) as a PNG.
    Plot(plot::Args),
    /// Feed a candump log through the daemon's control loop offline and diff the commands.
    Replay(replay::Args),
    /// Figures (IAE, overshoot, recovery, faults) of closed-loop runs recorded in candump logs.
    Summary(summary::Args),
    /// Compare the commands of two recorded runs (a HIL replay against the recording).
    Compare(compare::Args),
    /// Print a candump log's frames decoded through a DBC, as CSV on stdout.
    Decode(decode::Args),
    /// Watch a running imcd on the bus, read-only: state, speeds, command, faults, inputs.
    Monitor(monitor::Args),
    /// Write the man pages and shell completions into DIR (for scripts/package).
    #[command(hide = true)]
    GenerateDocs {
        /// The folder.
        dir: std::path::PathBuf,
    },
    /// Judge one fault-injection run from its candump log (a row of RELIABILITY.md's table).
    FaultCheck(fault_check::Args),
}

#[path = "../support/docs.rs"]
mod docs;

fn main() {
    // Die quietly on a closed pipe (`imcctl decode log | head`), as Unix filters do, instead
    // of panicking inside println!.
    // SAFETY: setting a signal disposition to SIG_DFL before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Design(a) => design::run(a),
        Command::Sim(a) => sim::run(a),
        Command::Robust(a) => robust::run(a),
        Command::Tune(a) => tune::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Fig42(a) => fig42::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Summary(a) => summary::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Decode(a) => decode::run(a).map(|()| 0),
        Command::Monitor(a) => monitor::run(a),
        Command::GenerateDocs { dir } => {
            docs::generate(<Cli as clap::CommandFactory>::command(), &dir).map(|()| 0)
        }
        Command::FaultCheck(a) => fault_check::run(a),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("imcctl: {e:#}");
            let bad_input = e.chain().any(|c| c.is::<args::BadInput>());
            std::process::exit(if bad_input { 2 } else { 1 });
        }
    }
}
