//! `imcd`: the speed-control daemon. Argument parsing, exit statuses and wiring only.
//!
//! Exit statuses (see `imcd::daemon::exit`): 0 ok (also after SIGTERM), 1 other failure,
//! 64 bad command line, 69 CAN bus or DBC unavailable, 78 invalid configuration.

use anyhow::Context;
use clap::Parser;
use imcd::daemon::config::{self, ConfigError, Overrides};
use imcd::daemon::{check, exit, logging, robust_check, run, setup};
use imcd::imc::Structure;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "imcd",
    version,
    about = "Vehicle speed control by 2-DOF Internal Model Control over SocketCAN"
)]
struct Cli {
    /// Configuration file (TOML). IMCD_SECTION__KEY environment variables override it.
    #[arg(long, value_name = "PATH", default_value = config::DEFAULT_PATH)]
    config: PathBuf,
    /// Validate the configuration, print the effective one and exit.
    #[arg(long)]
    check_config: bool,
    /// CAN interface, overriding bus.interface.
    #[arg(long, value_name = "NAME")]
    interface: Option<String>,
    /// Run a controller design whose closed loop is not stable (bench experiments only).
    #[arg(long)]
    allow_unstable: bool,
    /// More log detail: -v debug, -vv trace (RUST_LOG, when set, takes precedence).
    #[arg(short, long, action = clap::ArgAction::Count)]
    verbose: u8,
    /// Write the man page and shell completions into DIR and exit (for scripts/package).
    #[arg(long, value_name = "DIR", hide = true, exclusive = true)]
    generate_docs: Option<PathBuf>,
}

#[path = "support/docs.rs"]
mod docs;

fn main() -> ExitCode {
    imcd::daemon::rt::small_default_thread_stacks();
    imcd::daemon::rt::one_malloc_arena();
    if let Err(e) = imcd::daemon::shutdown::install() {
        eprintln!("imcd: cannot install the SIGTERM handler: {e}");
        return ExitCode::from(exit::FAILURE);
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version are not errors.
            let code = if e.use_stderr() {
                exit::USAGE
            } else {
                exit::OK
            };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            // Under journald a <3> prefix (LOG_ERR) files the line as an error.
            let prio = if std::env::var_os("JOURNAL_STREAM").is_some() {
                "<3>"
            } else {
                ""
            };
            eprintln!("{prio}imcd: {e:#}");
            ExitCode::from(exit_status(&e))
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    if let Some(dir) = &cli.generate_docs {
        return docs::generate(<Cli as clap::CommandFactory>::command(), dir);
    }
    let overrides = Overrides {
        interface: cli.interface,
        allow_unstable: cli.allow_unstable,
    };
    let cfg = config::load(&cli.config, &overrides)?;
    let prepared = setup::prepare(&cfg)?;
    if cli.check_config {
        // The DBC must carry every message and signal the loop uses.
        run::build_loop(&cfg, &prepared)?;
        let robust = robust_check::robust_check(&cfg, &prepared)?;
        print!("{}", check::check_config_report(&cfg, &prepared));
        print!("{}", check::robust_comment(&robust));
        return Ok(());
    }
    if cfg.control.require_robust {
        robust_check::robust_check(&cfg, &prepared)?;
    }
    let _log =
        logging::init(cfg.telemetry.log_format, cli.verbose).context("cannot start logging")?;
    for s in [Structure::OneDof, Structure::TwoDof] {
        let Ok(d) = prepared.structures.get(s) else {
            continue;
        };
        let v = &d.report.validation;
        if !v.stable {
            tracing::error!(
                "RUNNING AN UNSTABLE DESIGN (control.allow_unstable) for {s}: {}",
                v.verdict
            );
        }
        if !v.noise_ok {
            tracing::error!(
                "RUNNING A DESIGN ABOVE THE NOISE LIMIT (control.allow_high_noise) for {s}: noise amplification {:.3} > 20, {:.3} plant units of command per m/s of speed noise",
                v.noise_amplification,
                v.noise_gain_peak
            );
        }
    }
    if imcd::daemon::shutdown::requested() {
        tracing::info!("stop requested during start-up; nothing was sent");
        return Ok(());
    }
    let result = run::run(&cfg, &prepared);
    let dropped = logging::dropped_lines();
    if dropped > 0 {
        tracing::warn!("{dropped} log lines were dropped (the log writer could not keep up)");
    }
    result?;
    Ok(())
}

/// The status for an error, by its root cause's type.
fn exit_status(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| {
        c.is::<ConfigError>()
            || c.is::<setup::PrepareError>()
            || c.is::<robust_check::RobustError>()
    }) {
        return exit::CONFIG;
    }
    match e.downcast_ref::<run::RunError>() {
        Some(r) if r.is_unavailable() => exit::UNAVAILABLE,
        Some(run::RunError::Setup { .. } | run::RunError::Dbc { .. }) => exit::CONFIG,
        _ => exit::FAILURE,
    }
}
