//! `imcctl decode LOG [--dbc FILE]`.

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Write};
use std::path::PathBuf;

use anyhow::Context;
use imcd::can::{decode_log_csv, CsvError, Dbc};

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
    /// The DBC to decode with. Relative paths are taken from the current directory, so the
    /// default finds the project's bus contract when run from the repository root.
    #[arg(long, default_value = "dbc/imcd.dbc")]
    pub dbc: PathBuf,
}

/// Runs `imcctl decode`: CSV on stdout, summary on stderr.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dbc =
        Dbc::from_file(&args.dbc).map_err(|e| anyhow::anyhow!("DBC {}", e.in_file(&args.dbc)))?;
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
