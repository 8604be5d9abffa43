//! `imcctl fault-check LOG ...`: one fault-injection run judged from its candump log, printed
//! as a row of RELIABILITY.md's fault table (or JSON). Used by `scripts/faults`.

use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

use anyhow::{anyhow, bail, Context};
use imcd::can::Dbc;
use imcd::offline::fault_check::{
    check_log, first_release_ns, parse_fault_bits, plant_start_ns, reengage_word, tolerated,
    verdict, CaseSpec, Expect, Onset,
};

/// Arguments of `imcctl fault-check`.
#[derive(clap::Args)]
#[command(
    after_help = "Times: --from / --engage are seconds since the Unix epoch (the log's clock, as \
`date +%s.%N` prints it); --from-plant / --engage-plant are seconds from the emulator's start \
(its first WHEEL_SPEEDS frame in the log), as in its scenario. Exit status 0 PASS, 3 FAIL, 1 \
bad input."
)]
pub struct Args {
    /// The candump -L log of the run.
    log: PathBuf,
    /// The DBC.
    #[arg(long, default_value = "dbc/imcd.dbc")]
    dbc: PathBuf,
    /// The fault's name (first column).
    #[arg(long, default_value = "fault")]
    name: String,
    /// imcd's loop trigger (second column).
    #[arg(long, default_value = "timer")]
    mode: String,
    /// Where the fault begins, s since the epoch.
    #[arg(long, conflicts_with = "from_plant")]
    from: Option<String>,
    /// Where the fault begins, s from the emulator's start.
    #[arg(long)]
    from_plant: Option<f64>,
    /// "anomaly": the first bad or missing input frame from there; "marker": that time;
    /// "trip": where imcd's receive rule (with --stale-periods) first judges an input invalid.
    #[arg(long, default_value = "anomaly")]
    onset: String,
    /// bus.stale_periods, for --onset trip.
    #[arg(long, default_value_t = 5)]
    stale_periods: u32,
    /// The fresh engage request after the fault, s since the epoch.
    #[arg(long, conflicts_with = "engage_plant")]
    engage: Option<String>,
    /// The fresh engage request, s from the emulator's start.
    #[arg(long)]
    engage_plant: Option<f64>,
    /// imcd must report itself active within this long after the fresh request, ms.
    #[arg(long, default_value_t = 1500.0)]
    reengage_within_ms: f64,
    /// Judge only frames up to this time, s from the emulator's start (its end: imcd's
    /// shutdown safe command comes after it); default the whole log.
    #[arg(long)]
    until_plant: Option<f64>,
    /// The bound on onset -> safe command, ms.
    #[arg(long)]
    bound_ms: f64,
    /// At least one of these fault bits must be reported ("STALE_INPUT|CRC").
    #[arg(long, default_value = "")]
    expect_bits: String,
    /// Braking at the onset, the brake may fall by at most this much per frame, %; the last
    /// frame must be the safe command.
    #[arg(long)]
    ramp_max_fall_pct: Option<f64>,
    /// The envelope's release takes this many frames (`safety.fault_periods`): a fall of the
    /// onset's brake divided by it per frame is a ramp too.
    #[arg(long, default_value_t = 1)]
    ramp_frames: u32,
    /// Riding the fault out (never safe, no fault bit, active throughout) passes too.
    #[arg(long)]
    tolerate: bool,
    /// Measure instead from imcd's last ACTUATOR_CMD to the emulator releasing its actuator,
    /// from the emulator's --log-csv file.
    #[arg(long)]
    release_csv: Option<PathBuf>,
    /// Print the figures as JSON instead of a table row.
    #[arg(long)]
    json: bool,
}

/// `"1700000000.123456789"` -> ns.
fn epoch_ns(s: &str) -> anyhow::Result<u64> {
    let bad = || anyhow!("{s:?} is not a time in seconds since the epoch (like 1700000000.25)");
    let (sec, frac) = s.split_once('.').unwrap_or((s, ""));
    if sec.is_empty() || frac.len() > 9 || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return Err(bad());
    }
    let sec: u64 = sec.parse().map_err(|_| bad())?;
    let frac_ns: u64 = if frac.is_empty() {
        0
    } else {
        format!("{frac:0<9}").parse().map_err(|_| bad())?
    };
    sec.checked_mul(1_000_000_000)
        .and_then(|n| n.checked_add(frac_ns))
        .ok_or_else(bad)
}

fn open(p: &PathBuf) -> anyhow::Result<BufReader<File>> {
    Ok(BufReader::new(
        File::open(p).with_context(|| format!("opening {}", p.display()))?,
    ))
}

/// Runs `imcctl fault-check`.
pub fn run(a: Args) -> anyhow::Result<i32> {
    let dbc = Dbc::from_file(&a.dbc).with_context(|| format!("DBC {}", a.dbc.display()))?;
    let onset = match a.onset.as_str() {
        "anomaly" => Onset::FirstAnomaly,
        "marker" => Onset::Marker,
        "trip" => Onset::Trip {
            stale_periods: a.stale_periods,
        },
        o => bail!("--onset {o:?}: expected \"anomaly\", \"marker\" or \"trip\""),
    };
    if !(a.bound_ms.is_finite() && a.bound_ms > 0.0) {
        bail!(
            "--bound-ms must be a positive number of ms, got {}",
            a.bound_ms
        );
    }
    let bits_any = parse_fault_bits(&a.expect_bits).map_err(|e| anyhow!("--expect-bits: {e}"))?;
    let t0 = || {
        plant_start_ns(open(&a.log)?, &dbc).ok_or_else(|| {
            anyhow!(
                "{}: no WHEEL_SPEEDS frame, so no emulator start to count from",
                a.log.display()
            )
        })
    };
    let rel = |s: f64, t0: u64| -> anyhow::Result<u64> {
        if !(s.is_finite() && s >= 0.0) {
            bail!("a time from the emulator's start must be >= 0 s, got {s}");
        }
        Ok(t0 + (s * 1e9).round() as u64)
    };
    let from_ns = match (&a.from, a.from_plant) {
        (Some(s), _) => epoch_ns(s).context("--from")?,
        (None, Some(s)) => rel(s, t0()?)?,
        (None, None) => bail!("give --from or --from-plant (where the fault begins)"),
    };
    let engage_at_ns = match (&a.engage, a.engage_plant) {
        (Some(s), _) => Some(epoch_ns(s).context("--engage")?),
        (None, Some(s)) => Some(rel(s, t0()?)?),
        (None, None) => None,
    };
    let until_ns = match a.until_plant {
        Some(s) => rel(s, t0()?)?,
        None => u64::MAX,
    };
    let spec = CaseSpec {
        from_ns,
        onset,
        engage_at_ns,
        reengage_within_ns: (a.reengage_within_ms.max(0.0) * 1e6) as u64,
        until_ns,
    };
    let r = check_log(open(&a.log)?, &a.log.display().to_string(), &dbc, &spec)?;
    let measured_ms = match &a.release_csv {
        None => r.latency_ms,
        Some(csv) => r.last_cmd_ns.and_then(|last| {
            let t0 = t0().ok()?;
            let rel = first_release_ns(open(csv).ok()?, t0, last)?;
            Some(rel.saturating_sub(last) as f64 * 1e-6)
        }),
    };
    let e = Expect {
        bound_ms: a.bound_ms,
        bits_any,
        fresh_engage: engage_at_ns.is_some(),
        ramp_max_fall_pct: a.ramp_max_fall_pct,
        ramp_frames: a.ramp_frames,
        tolerate: a.tolerate,
    };
    let v = verdict(&r, measured_ms, &e);
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "name": a.name, "mode": a.mode, "bound_ms": a.bound_ms,
                "measured_ms": measured_ms, "result": r,
                "pass": v.is_ok(), "why": v.clone().err().unwrap_or_default(),
            })
        );
    } else {
        let bits = if r.fault_names.is_empty() {
            "none".to_string()
        } else {
            r.fault_names.join(" ")
        };
        let mut notes = v.clone().err().unwrap_or_default();
        if a.ramp_max_fall_pct.is_some() {
            notes.push(format!(
                "brake {:.1} % at the onset, largest fall per frame {:.2} %",
                r.brake_at_onset_pct, r.max_brake_fall_pct
            ));
        }
        println!(
            "| {} | {} | {:.0} | {} | {} | {} | {} | {} |",
            a.name,
            a.mode,
            a.bound_ms,
            match measured_ms {
                Some(m) => format!("{m:.1}"),
                None if a.tolerate && tolerated(&r) => "ridden out".to_string(),
                None => "never".to_string(),
            },
            bits,
            reengage_word(&r, e.fresh_engage),
            if v.is_ok() { "PASS" } else { "FAIL" },
            notes.join("; ")
        );
    }
    Ok(if v.is_ok() { 0 } else { 3 })
}

#[cfg(test)]
mod tests {
    use super::epoch_ns;

    #[test]
    fn epoch_times_keep_every_digit() {
        assert_eq!(
            epoch_ns("1700000000.123456789").unwrap(),
            1_700_000_000_123_456_789
        );
        assert_eq!(
            epoch_ns("1700000000.25").unwrap(),
            1_700_000_000_250_000_000
        );
        assert_eq!(epoch_ns("12").unwrap(), 12_000_000_000);
        for bad in ["", ".5", "1.2.3", "1.0000000001", "x", "-1.0"] {
            assert!(epoch_ns(bad).is_err(), "{bad}");
        }
    }
}
