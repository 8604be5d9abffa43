//! The log the offline part of `scripts/bench` (bench/parts/offline.sh) decodes and replays:
//! `benches/support/hour_log.rs`, the generator of `cargo bench --bench decode`, for a given
//! length of log.
//!
//! Usage: `bench_offline_log --seconds S --out FILE`; prints `{"frames": N, "seconds": S,
//! "bytes": B}` on stdout.

use anyhow::{bail, Context};
use imcd::can::Dbc;

#[path = "../benches/support/hour_log.rs"]
mod hour_log;

fn main() {
    if let Err(e) = run() {
        eprintln!("bench_offline_log: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> anyhow::Result<()> {
    let mut seconds: Option<u64> = None;
    let mut out = None;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut val = || it.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--seconds" => seconds = Some(val()?.parse().context("--seconds")?),
            "--out" => out = Some(std::path::PathBuf::from(val()?)),
            _ => bail!("unknown argument {a} (expected --seconds --out)"),
        }
    }
    let seconds = seconds.context("--seconds is required")?;
    let out = out.context("--out is required")?;
    let dbc = Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc"))?;
    let frames = hour_log::generate(&dbc, &out, seconds)
        .with_context(|| format!("writing {}", out.display()))?;
    let bytes = std::fs::metadata(&out)?.len();
    println!(
        "{}",
        serde_json::json!({"frames": frames, "seconds": seconds, "bytes": bytes})
    );
    Ok(())
}
