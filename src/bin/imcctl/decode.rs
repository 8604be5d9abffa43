//! `imcctl decode LOG [--dbc FILE]`.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Write};
use std::path::PathBuf;

use anyhow::Context;
use imcd::can::{decode_log_csv, CsvError};

/// Arguments of `imcctl decode`.
#[derive(clap::Args)]
#[command(
    after_help = "Columns: t,message, one MESSAGE.SIGNAL column per signal of the DBC \
(DBC order), check (ok, crc, dlc, range, counter-repeat, counter-jump, remote). Frames with \
identifiers the DBC does not know are counted on stderr."
)]
pub struct Args {
    /// The candump -l log file to decode ("-" reads standard input).
    pub log: PathBuf,
    #[arg(long, help = crate::files::DBC_HELP)]
    pub dbc: Option<PathBuf>,
    #[arg(long, help = crate::cut_log::STRICT_HELP)]
    pub strict: bool,
}

/// Runs `imcctl decode`: CSV on stdout, summary on stderr.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (dbc, _) = crate::files::load_dbc(args.dbc.as_deref())?;
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let summary = if args.log.as_os_str() == "-" {
        decode_log_csv(&dbc, io::stdin().lock(), &mut out)
    } else {
        let file =
            File::open(&args.log).with_context(|| format!("opening log {}", args.log.display()))?;
        decode_log_csv(&dbc, BufReader::new(file), &mut out)
    };
    let summary = match summary {
        Ok(s) => s,
        Err(e @ CsvError::Log(_)) => {
            anyhow::bail!("{}: {e}", args.log.display())
        }
        Err(e) => return Err(e.into()),
    };
    out.flush().context("writing CSV")?;
    let cut = summary.truncated.as_ref().map(ToString::to_string);
    crate::cut_log::check("decode", &args.log, cut.as_deref(), args.strict)?;
    let mut err = io::stderr().lock();
    let _ = writeln!(
        err,
        "imcctl decode: {} rows, {} failed checks, {} frames with unknown ids, {} error frames",
        summary.rows,
        summary.failed_checks,
        summary.unknown_frames(),
        summary.error_frames
    );
    if !summary.unknown_ids.is_empty() {
        let list: Vec<String> = summary
            .unknown_ids
            .iter()
            .take(20)
            .map(|(&(id, ext), n)| {
                if ext {
                    format!("{id:08X} x{n}")
                } else {
                    format!("{id:03X} x{n}")
                }
            })
            .collect();
        let more = summary.unknown_ids.len().saturating_sub(20);
        let _ = writeln!(
            err,
            "imcctl decode: unknown ids: {}{}",
            list.join(", "),
            if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            }
        );
    }
    Ok(())
}
