//! A candump log decoded through a DBC, as CSV: what `imcctl decode` prints.
//!
//! Columns: `t` (seconds since the Unix epoch, 6 decimals, 9 when the log has nanoseconds),
//! `message`, then one column `MESSAGE.SIGNAL` per signal of every message in DBC order, then
//! `check`. One row per frame whose identifier the DBC knows; cells of other messages' signals,
//! and of multiplexed signals the frame does not carry, are empty. Values are physical (scale
//! and offset applied, no value-table names), printed with the decimals the signal's factor
//! needs. `check` is the receive check of that frame against the previous frames of the same
//! message ([`RxMonitor`] without staleness): `ok`, `crc`, `dlc`, `range`, `counter-repeat`,
//! `counter-jump`, or `remote` for a remote frame. Frames failing CRC or range checks still
//! show their values; frames of the wrong length show none. Messages without counter or CRC
//! are `ok` unless their length or range is wrong.

use std::collections::BTreeMap;
use std::io::{self, BufRead, Write};

use super::candump::{LogError, LogReader};
use super::dbc::Dbc;
use super::frame::FrameKind;
use super::validity::{RxConfig, RxEvent, RxMonitor};

/// What a decode run saw besides the rows.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CsvSummary {
    /// Rows printed.
    pub rows: u64,
    /// Frames whose identifier the DBC does not know, by (identifier, extended).
    pub unknown_ids: BTreeMap<(u32, bool), u64>,
    /// CAN error frames (not printed).
    pub error_frames: u64,
    /// candump `DROPCOUNT:` notices skipped.
    pub dropcount_lines: u64,
    /// Rows whose check was not `ok`.
    pub failed_checks: u64,
    /// The log's last line was cut short ([`LogError::Truncated`]); the rows before it were
    /// written. The caller decides whether that is acceptable.
    pub truncated: Option<LogError>,
}

impl CsvSummary {
    /// Frames with identifiers the DBC does not know.
    pub fn unknown_frames(&self) -> u64 {
        self.unknown_ids.values().sum()
    }
}

/// Why a decode run stopped.
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// A log line could not be read; rows before it were written.
    #[error("{0}")]
    Log(#[from] LogError),
    /// Writing the CSV failed.
    #[error("writing CSV: {0}")]
    Write(#[from] io::Error),
}

/// Decodes `log` through `dbc` and writes CSV to `out`. Stops at the first malformed line,
/// after flushing the rows before it; a malformed last line is not an error but
/// [`CsvSummary::truncated`].
pub fn decode_log_csv<R: BufRead, W: Write>(
    dbc: &Dbc,
    log: R,
    out: &mut W,
) -> Result<CsvSummary, CsvError> {
    let result = run(dbc, log, out);
    let flushed = out.flush();
    let summary = result?;
    flushed?;
    Ok(summary)
}

fn run<R: BufRead, W: Write>(dbc: &Dbc, log: R, out: &mut W) -> Result<CsvSummary, CsvError> {
    let messages = dbc.messages();
    let mut first_column = Vec::with_capacity(messages.len());
    let mut columns = 0;
    write!(out, "t,message")?;
    for m in messages {
        first_column.push(columns);
        for s in m.signals() {
            write!(out, ",{}.{}", m.name(), s.name())?;
            columns += 1;
        }
    }
    writeln!(out, ",check")?;

    let mut monitors: Vec<RxMonitor> = messages
        .iter()
        .map(|m| {
            RxMonitor::new(RxConfig::new(
                u64::MAX / 4,
                m.counter_modulus().unwrap_or(0),
            ))
        })
        .collect();
    let mut values = vec![
        0.0;
        messages
            .iter()
            .map(|m| m.signals().len())
            .max()
            .unwrap_or(0)
    ];
    let mut summary = CsvSummary::default();
    let mut reader = LogReader::new(log);
    for rec in reader.by_ref() {
        let rec = match rec {
            Ok(rec) => rec,
            Err(e @ LogError::Truncated { .. }) => {
                summary.truncated = Some(e);
                break;
            }
            Err(e) => return Err(e.into()),
        };
        if rec.error_frame {
            summary.error_frames += 1;
            continue;
        }
        let frame = &rec.frame;
        let Some(mi) = dbc.message_index(frame.id(), frame.is_extended()) else {
            *summary
                .unknown_ids
                .entry((frame.id(), frame.is_extended()))
                .or_default() += 1;
            continue;
        };
        let m = &messages[mi];
        let vals = &mut values[..m.signals().len()];
        let (outcome, check) = if frame.kind() == FrameKind::Remote {
            (None, "remote")
        } else {
            let outcome = m.unpack(frame, vals);
            let event = monitors[mi].observe(rec.t_ns, &outcome);
            (outcome.ok(), event.as_str())
        };
        if check != RxEvent::Ok.as_str() {
            summary.failed_checks += 1;
        }
        write_time(out, rec.t_ns)?;
        write!(out, ",{}", m.name())?;
        let before = first_column[mi];
        let after = columns - before - m.signals().len();
        commas(out, before)?;
        for (i, s) in m.signals().iter().enumerate() {
            out.write_all(b",")?;
            let Some(info) = &outcome else { continue };
            if !m.carries(i, info) || vals[i].is_nan() {
                continue;
            }
            // -0.0 prints as 0.
            let v = if vals[i] == 0.0 { 0.0 } else { vals[i] };
            match s.decimals() {
                Some(d) => write!(out, "{:.*}", usize::from(d), v)?,
                None => write!(out, "{v}")?,
            }
        }
        commas(out, after)?;
        writeln!(out, ",{check}")?;
        summary.rows += 1;
    }
    summary.dropcount_lines = reader.dropcount_lines();
    Ok(summary)
}

fn commas<W: Write>(out: &mut W, n: usize) -> io::Result<()> {
    const C: &[u8; 64] = &[b','; 64];
    let mut n = n;
    while n > 0 {
        let k = n.min(C.len());
        out.write_all(&C[..k])?;
        n -= k;
    }
    Ok(())
}

fn write_time<W: Write>(out: &mut W, t_ns: u64) -> io::Result<()> {
    let secs = t_ns / 1_000_000_000;
    let ns = t_ns % 1_000_000_000;
    if ns.is_multiple_of(1_000) {
        write!(out, "{secs}.{:06}", ns / 1_000)
    } else {
        write!(out, "{secs}.{ns:09}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DBC: &str = r#"
VERSION ""
NS_ :
BS_:
BU_: A
BO_ 256 ONE: 2 A
 SG_ X : 0|8@1+ (0.5,0) [0|100] "" A
 SG_ ONE_COUNTER : 8|4@1+ (1,0) [0|15] "" A
BO_ 512 TWO: 1 A
 SG_ Y : 0|8@1- (1,-3) [0|0] "" A
"#;

    fn csv(log: &str) -> (String, Result<CsvSummary, CsvError>) {
        let dbc = Dbc::parse(DBC).expect("dbc");
        let mut out = Vec::new();
        let r = decode_log_csv(&dbc, log.as_bytes(), &mut out);
        (String::from_utf8(out).expect("utf8"), r)
    }

    #[test]
    fn rows_columns_and_checks() {
        let log = "(1.000000) c 100#0A00\n(1.010000) c 100#0B01\n(1.020000) c 100#0C01\n\
                   (1.030000) c 100#0D05\n(1.040000) c 200#FF\n(1.050000) c 300#00\n\
                   (1.060000) c 100#0D\n(1.070000) c 20000004#0000000000000000\n";
        let (text, r) = csv(log);
        let s = r.expect("ok");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "t,message,ONE.X,ONE.ONE_COUNTER,TWO.Y,check");
        assert_eq!(lines[1], "1.000000,ONE,5.0,0,,ok");
        assert_eq!(lines[2], "1.010000,ONE,5.5,1,,ok");
        assert_eq!(lines[3], "1.020000,ONE,6.0,1,,counter-repeat");
        assert_eq!(lines[4], "1.030000,ONE,6.5,5,,counter-jump");
        assert_eq!(lines[5], "1.040000,TWO,,,-4,ok");
        assert_eq!(lines[6], "1.060000,ONE,,,,dlc");
        assert_eq!(lines.len(), 7);
        assert_eq!(s.rows, 6);
        assert_eq!(s.unknown_frames(), 1);
        assert_eq!(s.unknown_ids.get(&(0x300, false)), Some(&1));
        assert_eq!(s.error_frames, 1);
        assert_eq!(s.failed_checks, 3);
    }

    #[test]
    fn malformed_line_stops_after_printed_rows() {
        let (text, r) = csv("(1.000000) c 100#0A00\n(1.0) c 100#0A01\n(2.000000) c 100#0A02\n");
        let e = r.expect_err("malformed");
        assert!(e.to_string().starts_with("line 2: bad timestamp"), "{e}");
        assert_eq!(
            text.lines().count(),
            2,
            "header and the first row stay printed"
        );
    }

    #[test]
    fn a_cut_last_line_is_reported_not_an_error() {
        let (text, r) = csv("(1.000000) c 100#0A00\n(1.010000) c 100#0B01\n(1.02");
        let s = r.expect("the rows before the cut");
        assert_eq!(s.rows, 2);
        assert_eq!(text.lines().count(), 3);
        assert!(matches!(
            s.truncated,
            Some(LogError::Truncated { line: 3, .. })
        ));
    }
}
