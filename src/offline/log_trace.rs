//! A candump log of a closed-loop run turned into a [`Trace`] (speed, set point, command over
//! time) and what imcd reported in it (supervisor states, fault bits), for plots and summaries.

use std::io::BufRead;

use crate::can::{Dbc, LogError, LogReader, MessageCodec};
use crate::daemon::signals;

use super::trace::{Trace, TraceError};

/// What a log says besides the trace.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogFacts {
    /// IMCD_STATUS.FAULT_BITS once armed, as (t_s, bits) for each status frame with bits set
    /// (state not Off: while Off, at start-up before the vehicle's frames arrive, missing
    /// inputs are expected and not faults).
    pub faults: Vec<(f64, u16)>,
    /// Supervisor state changes seen in IMCD_STATUS, as (t_s, state code).
    pub states: Vec<(f64, u8)>,
    /// Frames whose CRC or length did not check out (any message of the DBC).
    pub bad_frames: u64,
    /// Log time of the first VEHICLE_DYNAMICS frame, s since the Unix epoch: the trace's
    /// t = 0, which is the emulator's start (it sends from its t = 0).
    pub t0_s: f64,
    /// The log's last line was cut short (power lost while logging): the trace holds every
    /// line before it. The caller decides whether to accept that.
    pub truncated: Option<LogError>,
}

/// Message names the conversion looks for.
#[derive(Clone, Debug)]
pub struct LogNames {
    /// Speed source (VEHICLE_SPEED).
    pub vehicle_dynamics: String,
    /// Set speed source.
    pub cruise: String,
    /// imcd's command.
    pub actuator: String,
    /// imcd's status.
    pub status: String,
}

impl Default for LogNames {
    fn default() -> Self {
        LogNames {
            vehicle_dynamics: "VEHICLE_DYNAMICS".into(),
            cruise: "CRUISE_CMD".into(),
            actuator: "ACTUATOR_CMD".into(),
            status: "IMCD_STATUS".into(),
        }
    }
}

fn find<'a>(dbc: &'a Dbc, name: &str, path: &str) -> Result<&'a MessageCodec, TraceError> {
    dbc.message(name).ok_or_else(|| TraceError::Format {
        path: path.to_string(),
        line: 0,
        what: format!("the DBC has no message {name}"),
    })
}

fn sig(m: &MessageCodec, name: &str, path: &str) -> Result<usize, TraceError> {
    m.signal_index(name).ok_or_else(|| TraceError::Format {
        path: path.to_string(),
        line: 0,
        what: format!("message {} has no signal {name}", m.name()),
    })
}

/// Reads `log` into a trace sampled at each VEHICLE_DYNAMICS frame: t (s from the first
/// VEHICLE_DYNAMICS frame), y = VEHICLE_SPEED (m/s), r = the set speed while imcd reports itself active (NaN
/// otherwise), u = the latest command as effort (throttle/pct_per_unit - brake/pct_per_unit),
/// d = NaN (the bus does not carry the disturbance).
pub fn trace_from_log(
    log: impl BufRead,
    path: &str,
    dbc: &Dbc,
    names: &LogNames,
    pct_per_unit: f64,
) -> Result<(Trace, LogFacts), TraceError> {
    let dynm = find(dbc, &names.vehicle_dynamics, path)?;
    let cru = find(dbc, &names.cruise, path)?;
    let act = find(dbc, &names.actuator, path)?;
    let st = find(dbc, &names.status, path)?;
    let (i_speed, i_set) = (
        sig(dynm, signals::VEHICLE_SPEED, path)?,
        sig(cru, signals::SET_SPEED, path)?,
    );
    let (i_thr, i_brk, i_act) = (
        sig(act, signals::THROTTLE_PCT, path)?,
        sig(act, signals::BRAKE_PCT, path)?,
        sig(act, signals::ACTIVE, path)?,
    );
    let (i_state, i_faults) = (
        sig(st, signals::STATE, path)?,
        sig(st, signals::FAULT_BITS, path)?,
    );
    let mut vals = vec![0.0; 16];
    let mut tr = Trace {
        label: std::path::Path::new(path)
            .file_stem()
            .map_or_else(|| path.to_string(), |s| s.to_string_lossy().into_owned()),
        ..Trace::default()
    };
    let mut facts = LogFacts::default();
    let (mut set, mut u, mut active) = (f64::NAN, 0.0, false);
    let mut t0: Option<u64> = None;
    let t_of = |t0: Option<u64>, t_ns: u64| t0.map_or(0.0, |t0| (t_ns as f64 - t0 as f64) * 1e-9);
    for rec in LogReader::new(log) {
        let rec = match rec {
            Ok(rec) => rec,
            Err(e @ LogError::Truncated { .. }) => {
                facts.truncated = Some(e);
                break;
            }
            Err(e) => {
                return Err(TraceError::Format {
                    path: path.to_string(),
                    line: e.line() as usize,
                    what: e.reason().to_string(),
                })
            }
        };
        if rec.error_frame {
            continue;
        }
        let Some(m) = dbc.message_by_id(rec.frame.id(), rec.frame.is_extended()) else {
            continue;
        };
        vals.resize(m.signals().len(), 0.0);
        if m.decode(&rec.frame, &mut vals).is_err() {
            facts.bad_frames += 1;
            continue;
        }
        if m.id() == cru.id() {
            set = vals[i_set];
        } else if m.id() == act.id() {
            u = vals[i_thr] / pct_per_unit - vals[i_brk] / pct_per_unit;
            active = vals[i_act] >= 0.5;
        } else if m.id() == st.id() {
            let code = vals[i_state] as u8;
            let bits = vals[i_faults] as u16;
            if code != crate::can::contract::state::OFF && bits != 0 {
                facts.faults.push((t_of(t0, rec.t_ns), bits));
            }
            if facts.states.last().is_none_or(|&(_, c)| c != code) {
                facts.states.push((t_of(t0, rec.t_ns), code));
            }
        } else if m.id() == dynm.id() {
            t0.get_or_insert(rec.t_ns);
            tr.push(
                t_of(t0, rec.t_ns),
                if active { set } else { f64::NAN },
                vals[i_speed],
                u,
                f64::NAN,
            );
        }
    }
    facts.t0_s = t0.unwrap_or(0) as f64 * 1e-9;
    Ok((tr, facts))
}

/// Reads a candump log file into a trace (see [`trace_from_log`]).
pub fn load_log(
    path: &std::path::Path,
    dbc: &Dbc,
    names: &LogNames,
    pct_per_unit: f64,
) -> Result<(Trace, LogFacts), TraceError> {
    let f = std::fs::File::open(path).map_err(|source| TraceError::Io {
        path: path.display().to_string(),
        source,
    })?;
    trace_from_log(
        std::io::BufReader::new(f),
        &path.display().to_string(),
        dbc,
        names,
        pct_per_unit,
    )
}
