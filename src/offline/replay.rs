//! Offline replay: the sensor and cruise frames of a candump log through the same control
//! loop (controller + safety envelope) the daemon runs, on a clock taken from the log's
//! timestamps (no bus, no wall clock), writing the commands it would have sent as a candump
//! log and diffing them against the commands recorded in the log.
//!
//! Ticks: by default the loop ticks exactly where the log recorded one of imcd's ACTUATOR_CMD
//! frames, after every frame logged before it, so each recorded command is compared with the
//! command the code computes from the same inputs. Logs without recorded commands tick at the
//! loop rate from the first frame instead. Replaying the same log twice gives the same bytes.

use std::io::{BufRead, Write};

use serde::Serialize;

use crate::can::{Dbc, Frame, LogError, LogReader, LogWriter, MessageCodec, Received};
use crate::daemon::control_loop::{ControlLoop, LoopHealth};
use crate::daemon::signals;

/// Where the loop ticks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TickSource {
    /// At each recorded ACTUATOR_CMD.
    Recorded,
    /// At the loop rate, from the first frame.
    Rate,
}

/// Largest difference of one command signal.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SignalDiff {
    /// The signal.
    pub signal: &'static str,
    /// max |replayed - recorded|, in the signal's unit.
    pub max_abs_error: f64,
}

/// The first command that differs by more than the tolerance.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Divergence {
    /// Log time, s since the Unix epoch.
    pub t_s: f64,
    /// Tick number (0-based).
    pub tick: u64,
    /// The signal.
    pub signal: &'static str,
    /// What the log has.
    pub recorded: f64,
    /// What the replay computed.
    pub replayed: f64,
}

/// What a replay found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayReport {
    /// How ticks were placed.
    pub ticks_from: TickSource,
    /// Log lines read.
    pub frames_read: u64,
    /// Ticks run.
    pub ticks: u64,
    /// Recorded commands compared.
    pub compared: u64,
    /// Per-signal largest differences.
    pub diffs: Vec<SignalDiff>,
    /// Commands differing by more than the tolerance.
    pub diverged_ticks: u64,
    /// The first of them.
    pub first_divergence: Option<Divergence>,
    /// The tolerance used, in each signal's unit.
    pub tolerance: f64,
    /// The log's last command was imcd's shutdown frame (the safe command after SIGTERM),
    /// which is not a tick and is not compared.
    pub ended_with_safe_command: bool,
    /// The log's last line was cut short (power lost while logging): what was wrong with it
    /// (`line N: ...`). Everything before it was replayed; the caller decides whether to accept.
    pub truncated: Option<String>,
}

impl ReplayReport {
    /// True when every compared command matched within the tolerance.
    pub fn matches(&self) -> bool {
        self.diverged_ticks == 0
    }
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A log line is malformed (its number is named).
    #[error("log {0}")]
    Log(#[from] LogError),
    /// Writing the output failed.
    #[error("writing the replayed log: {0}")]
    Write(#[from] std::io::Error),
    /// The DBC lacks the command message (or one of its signals).
    #[error("{0:?} is not in the DBC")]
    NoMessage(String),
}

const COMPARED: [&str; 3] = [signals::THROTTLE_PCT, signals::BRAKE_PCT, signals::ACTIVE];

/// A tick whose recorded command is not yet known to be a tick's.
struct Pending {
    t_ns: u64,
    tick: u64,
    recorded: Frame,
    actuator: Frame,
    status: Option<Frame>,
}

/// Decodes and compares command frames.
struct Comparer<'a> {
    act: &'a MessageCodec,
    idx: Vec<usize>,
    rec: Vec<f64>,
    rep: Vec<f64>,
    tolerance: f64,
}

impl Comparer<'_> {
    /// True when `f` is a safe command: not active, no throttle.
    fn is_safe(&mut self, f: &Frame) -> bool {
        self.act.decode(f, &mut self.rec).is_ok()
            && self.rec[self.idx[2]] < 0.5
            && self.rec[self.idx[0]] == 0.0
    }
}

/// Writes a tick's frames and compares its command with the recorded one.
fn finish<W: Write>(
    p: Pending,
    c: &mut Comparer,
    rep: &mut ReplayReport,
    out: &mut LogWriter<W>,
    iface: &str,
) -> std::io::Result<()> {
    out.write_frame(p.t_ns, iface, &p.actuator)?;
    if let Some(s) = p.status {
        out.write_frame(p.t_ns, iface, &s)?;
    }
    if c.act.decode(&p.recorded, &mut c.rec).is_err()
        || c.act.decode(&p.actuator, &mut c.rep).is_err()
    {
        return Ok(());
    }
    rep.compared += 1;
    let mut diverged = false;
    for (k, &i) in c.idx.iter().enumerate() {
        let e = (c.rep[i] - c.rec[i]).abs();
        rep.diffs[k].max_abs_error = rep.diffs[k].max_abs_error.max(e);
        if e > c.tolerance {
            diverged = true;
            if rep.first_divergence.is_none() {
                rep.first_divergence = Some(Divergence {
                    t_s: p.t_ns as f64 * 1e-9,
                    tick: p.tick,
                    signal: COMPARED[k],
                    recorded: c.rec[i],
                    replayed: c.rep[i],
                });
            }
        }
    }
    if diverged {
        rep.diverged_ticks += 1;
    }
    Ok(())
}

/// Replays `log` through `lp`, writing the replayed commands (and status frames) to `out`.
#[allow(clippy::too_many_arguments)]
pub fn replay<R: BufRead, W: Write>(
    log: R,
    mut lp: ControlLoop,
    dbc: &Dbc,
    actuator_message: &str,
    period_ns: u64,
    ticks_from: TickSource,
    tolerance: f64,
    out: &mut LogWriter<W>,
) -> Result<ReplayReport, ReplayError> {
    let act: &MessageCodec = dbc
        .message(actuator_message)
        .ok_or_else(|| ReplayError::NoMessage(actuator_message.to_string()))?;
    let idx: Vec<usize> = COMPARED
        .iter()
        .map(|s| {
            act.signal_index(s)
                .ok_or_else(|| ReplayError::NoMessage(format!("{actuator_message}.{s}")))
        })
        .collect::<Result<_, _>>()?;
    let n = act.signals().len();
    let mut cmp = Comparer {
        act,
        idx,
        rec: vec![0.0; n],
        rep: vec![0.0; n],
        tolerance,
    };
    let mut pending: Option<Pending> = None;
    let mut rep = ReplayReport {
        ticks_from,
        frames_read: 0,
        ticks: 0,
        compared: 0,
        diffs: COMPARED
            .iter()
            .map(|s| SignalDiff {
                signal: s,
                max_abs_error: 0.0,
            })
            .collect(),
        diverged_ticks: 0,
        first_divergence: None,
        tolerance,
        ended_with_safe_command: false,
        truncated: None,
    };
    let mut iface = String::from("vcan0");
    let mut next_tick: Option<u64> = None;
    for rec in LogReader::new(log) {
        let rec = match rec {
            Ok(rec) => rec,
            Err(e @ LogError::Truncated { .. }) => {
                rep.truncated = Some(e.to_string());
                break;
            }
            Err(e) => return Err(e.into()),
        };
        rep.frames_read += 1;
        if rec.error_frame {
            continue;
        }
        iface.clone_from(&rec.iface);
        let is_command = rec.frame.id() == act.id() && rec.frame.is_extended() == act.is_extended();
        if ticks_from == TickSource::Rate {
            let first = *next_tick.get_or_insert(rec.t_ns + period_ns);
            let mut t = first;
            while t <= rec.t_ns {
                let o = lp.tick(t, LoopHealth::OK);
                out.write_frame(t, &iface, &o.actuator)?;
                if let Some(s) = o.status {
                    out.write_frame(t, &iface, &s)?;
                }
                rep.ticks += 1;
                t += period_ns;
            }
            next_tick = Some(t);
        }
        if is_command {
            if ticks_from == TickSource::Recorded {
                // Judged when the next command (or the end) shows it was not imcd's last frame:
                // after SIGTERM imcd sends one more, the safe command, which is no tick.
                if let Some(p) = pending.take() {
                    finish(p, &mut cmp, &mut rep, out, &iface)?;
                }
                let o = lp.tick(rec.t_ns, LoopHealth::OK);
                pending = Some(Pending {
                    t_ns: rec.t_ns,
                    tick: rep.ticks,
                    recorded: rec.frame,
                    actuator: o.actuator,
                    status: o.status,
                });
                rep.ticks += 1;
            }
            // imcd never receives its own commands; a recorded one is not an input.
            continue;
        }
        lp.on_frame(&Received {
            frame: rec.frame,
            t_ns: rec.t_ns,
        });
    }
    if let Some(p) = pending.take() {
        if cmp.is_safe(&p.recorded) {
            out.write_frame(p.t_ns, &iface, &lp.safe_frame())?;
            rep.ended_with_safe_command = true;
        } else {
            finish(p, &mut cmp, &mut rep, out, &iface)?;
        }
    }
    out.flush()?;
    Ok(rep)
}
