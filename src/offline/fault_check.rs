//! One fault-injection run judged from its candump log (kernel receive timestamps): when the
//! fault showed on the bus, when imcd's first safe command followed, which fault bits imcd
//! reported, and whether re-engaging took a fresh request. `scripts/faults` runs one case per
//! fault and builds RELIABILITY.md's table from these figures.
//!
//! The safe command is an ACTUATOR_CMD with ACTIVE = 0 and THROTTLE_PCT = 0 (the safety
//! envelope's safe command; a brake may still be ramping down). Supervisor states come from
//! IMCD_STATUS, which only imcd sends, so a foreign sender on ACTUATOR_CMD cannot fake them.

use std::io::BufRead;

use serde::Serialize;

use crate::can::contract::{fault, message, signal, state};
use crate::can::{Dbc, LogReader, MessageCodec};

/// How the fault's onset is found in the log.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Onset {
    /// The given time itself (faults outside the frames: signals, links, foreign frames).
    Marker,
    /// The first anomalous or missing frame of WHEEL_SPEEDS or VEHICLE_DYNAMICS at or after
    /// the given time (less half a cycle): a bad CRC, length, range or counter, or a frame
    /// missing for more than 1.5 cycles (the onset is then when it was due).
    FirstAnomaly,
    /// The first time at or after the given time that imcd's receive rule
    /// ([`crate::can::RxMonitor`] with the message's DBC cycle time and `stale_periods` loop
    /// periods of 10 ms) judges WHEEL_SPEEDS or VEHICLE_DYNAMICS invalid: for random losses,
    /// which the rule tolerates one at a time by design, the fault is the pattern it trips on.
    Trip {
        /// `bus.stale_periods` (10 ms loop periods).
        stale_periods: u32,
    },
}

/// What to judge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CaseSpec {
    /// Where the fault begins (ns since the Unix epoch, the log's clock).
    pub from_ns: u64,
    /// How the onset is found from there.
    pub onset: Onset,
    /// When a fresh engage request was made after the fault cleared (None: none was).
    pub engage_at_ns: Option<u64>,
    /// How long after the fresh request imcd may take to report itself active again, ns.
    pub reengage_within_ns: u64,
    /// Frames after this are not judged (the emulator's end, before imcd is stopped and sends
    /// its shutdown safe command); `u64::MAX` judges the whole log.
    pub until_ns: u64,
}

/// The figures of one run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CaseResult {
    /// imcd reported itself active in its last status before the onset.
    pub engaged_before: bool,
    /// The state of that last status (None: no status before the onset).
    pub state_before: Option<u8>,
    /// The onset found, ns since the epoch.
    pub onset_ns: Option<u64>,
    /// The first safe ACTUATOR_CMD at or after the onset (and before the fresh request), ns
    /// since the epoch.
    pub safe_ns: Option<u64>,
    /// `safe_ns - onset_ns`, ms.
    pub latency_ms: Option<f64>,
    /// FAULT_BITS reported from the onset to the fresh request (or the log's end), OR-ed.
    pub fault_bits: u16,
    /// Their names.
    pub fault_names: Vec<&'static str>,
    /// imcd reported itself active after the onset and before any fresh request.
    pub active_without_request: bool,
    /// imcd reported itself active within the allowed time after the fresh request (None
    /// when there was no request).
    pub reengaged: Option<bool>,
    /// The last ACTUATOR_CMD in the log, and whether it was the safe command.
    pub last_cmd_ns: Option<u64>,
    /// True when the log's last ACTUATOR_CMD is the safe command.
    pub last_cmd_safe: bool,
    /// BRAKE_PCT of the last ACTUATOR_CMD before the onset.
    pub brake_at_onset_pct: f64,
    /// The largest fall of BRAKE_PCT between consecutive ACTUATOR_CMD frames from the onset
    /// on (a release ramp keeps it at the rate limit times the period).
    pub max_brake_fall_pct: f64,
    /// The largest BRAKE_PCT from the onset on: the loop may still raise the brake for a
    /// frame before it sees the stop, and the release starts from there.
    pub peak_brake_after_onset_pct: f64,
    /// Frames in the log (all identifiers).
    pub frames: u64,
}

/// Why a log could not be judged.
#[derive(Debug, thiserror::Error)]
pub enum FaultCheckError {
    /// The log has a malformed line.
    #[error("{path}: {what}")]
    Log {
        /// The log.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// The DBC lacks a message or signal the check reads.
    #[error("the DBC has no {0}")]
    Dbc(String),
}

struct Msg<'a> {
    codec: &'a MessageCodec,
    vals: Vec<f64>,
}

impl<'a> Msg<'a> {
    fn new(dbc: &'a Dbc, name: &str) -> Result<Self, FaultCheckError> {
        let codec = dbc
            .message(name)
            .ok_or_else(|| FaultCheckError::Dbc(format!("message {name}")))?;
        Ok(Msg {
            codec,
            vals: vec![0.0; codec.signals().len()],
        })
    }
    fn idx(&self, name: &str) -> Result<usize, FaultCheckError> {
        self.codec
            .signal_index(name)
            .ok_or_else(|| FaultCheckError::Dbc(format!("signal {}.{name}", self.codec.name())))
    }
    fn is(&self, id: u32, ext: bool) -> bool {
        self.codec.id() == id && self.codec.is_extended() == ext
    }
}

/// Per-stream watch for the first anomaly.
struct Watch {
    cycle_ns: u64,
    last_ns: Option<u64>,
    last_counter: Option<u8>,
    modulus: u16,
}

impl Watch {
    /// The onset this frame reveals (a gap before it, or the frame itself being bad).
    fn frame(&mut self, t_ns: u64, bad: bool, counter: Option<u8>, start_ns: u64) -> Option<u64> {
        let mut hit = None;
        if let Some(last) = self.last_ns {
            if t_ns.saturating_sub(last) * 2 > self.cycle_ns * 3 && last + self.cycle_ns >= start_ns
            {
                hit = Some(last + self.cycle_ns);
            }
        }
        let counter_bad = match (self.last_counter, counter) {
            (Some(a), Some(b)) if self.modulus > 0 => {
                (u16::from(a) + 1) % self.modulus != u16::from(b)
            }
            _ => false,
        };
        if hit.is_none() && t_ns >= start_ns && (bad || counter_bad) {
            hit = Some(t_ns);
        }
        self.last_ns = Some(t_ns);
        if !bad {
            self.last_counter = counter;
        }
        hit
    }
    /// The onset of a stream that stopped for good before `end_ns`.
    fn silent_until(&self, end_ns: u64, start_ns: u64) -> Option<u64> {
        let last = self.last_ns?;
        (end_ns.saturating_sub(last) * 2 > self.cycle_ns * 3 && last + self.cycle_ns >= start_ns)
            .then_some(last + self.cycle_ns)
    }
}

/// Judges one run's log (see the module documentation).
pub fn check_log(
    log: impl BufRead,
    path: &str,
    dbc: &Dbc,
    spec: &CaseSpec,
) -> Result<CaseResult, FaultCheckError> {
    let mut records = Vec::new();
    for rec in LogReader::new(log) {
        let rec = rec.map_err(|e| FaultCheckError::Log {
            path: path.to_string(),
            what: e.to_string(),
        })?;
        if rec.t_ns <= spec.until_ns {
            records.push(rec);
        }
    }
    let mut act = Msg::new(dbc, message::ACTUATOR_CMD)?;
    let mut st = Msg::new(dbc, message::IMCD_STATUS)?;
    let (i_active, i_thr, i_brk) = (
        act.idx(signal::ACTIVE)?,
        act.idx(signal::THROTTLE_PCT)?,
        act.idx(signal::BRAKE_PCT)?,
    );
    let (i_state, i_bits) = (st.idx(signal::STATE)?, st.idx(signal::FAULT_BITS)?);
    let mut r = CaseResult {
        frames: records.len() as u64,
        ..CaseResult::default()
    };
    r.onset_ns = match spec.onset {
        Onset::Marker => Some(spec.from_ns),
        Onset::FirstAnomaly => first_anomaly(&records, dbc, spec.from_ns)?,
        Onset::Trip { stale_periods } => first_trip(&records, dbc, spec.from_ns, stale_periods)?,
    };
    let onset = r.onset_ns.unwrap_or(u64::MAX);
    let engage_at = spec.engage_at_ns.unwrap_or(u64::MAX);
    let mut last_state: Option<u8> = None;
    let mut last_brake: Option<f64> = None;
    let mut before_seen = false;
    for rec in records.iter().filter(|r| !r.error_frame) {
        let t = rec.t_ns;
        let after = t >= onset;
        if after && !before_seen {
            before_seen = true;
            r.state_before = last_state;
            r.engaged_before = last_state == Some(state::ACTIVE);
            r.brake_at_onset_pct = last_brake.unwrap_or(0.0);
        }
        let (id, ext) = (rec.frame.id(), rec.frame.is_extended());
        if act.is(id, ext) {
            if act.codec.decode(&rec.frame, &mut act.vals).is_err() {
                continue;
            }
            let v = &act.vals;
            let safe = v[i_active] < 0.5 && v[i_thr] == 0.0;
            if after {
                // A safe command after the fresh request is not the fault's doing.
                if r.safe_ns.is_none() && safe && t < engage_at {
                    r.safe_ns = Some(t);
                }
                if let Some(b) = last_brake {
                    r.max_brake_fall_pct = r.max_brake_fall_pct.max(b - v[i_brk]);
                }
                r.peak_brake_after_onset_pct = r.peak_brake_after_onset_pct.max(v[i_brk]);
            }
            last_brake = Some(v[i_brk]);
            r.last_cmd_ns = Some(t);
            r.last_cmd_safe = safe;
        } else if st.is(id, ext) {
            if st.codec.decode(&rec.frame, &mut st.vals).is_err() {
                continue;
            }
            let code = st.vals[i_state] as u8;
            if after && t < engage_at {
                r.fault_bits |= st.vals[i_bits] as u16;
                if code == state::ACTIVE && r.safe_ns.is_some() {
                    r.active_without_request = true;
                }
            }
            if t >= engage_at && t <= engage_at.saturating_add(spec.reengage_within_ns) {
                r.reengaged = Some(r.reengaged.unwrap_or(false) || code == state::ACTIVE);
            }
            last_state = Some(code);
        }
    }
    if !before_seen {
        r.state_before = last_state;
        r.engaged_before = last_state == Some(state::ACTIVE);
        r.brake_at_onset_pct = last_brake.unwrap_or(0.0);
    }
    if spec.engage_at_ns.is_some() && r.reengaged.is_none() {
        r.reengaged = Some(false);
    }
    if let (Some(o), Some(s)) = (r.onset_ns, r.safe_ns) {
        r.latency_ms = Some(s.saturating_sub(o) as f64 * 1e-6);
    }
    r.fault_names = fault_names(r.fault_bits);
    Ok(r)
}

/// The first time from `from_ns` at which a receive monitor configured as imcd configures
/// its own (see [`Onset::Trip`]) turns invalid, judged at every frame's time.
fn first_trip(
    records: &[crate::can::LogRecord],
    dbc: &Dbc,
    from_ns: u64,
    stale_periods: u32,
) -> Result<Option<u64>, FaultCheckError> {
    let mut inputs = [
        Msg::new(dbc, message::WHEEL_SPEEDS)?,
        Msg::new(dbc, message::VEHICLE_DYNAMICS)?,
    ];
    let mut monitors = Vec::new();
    for m in &inputs {
        let mut cfg = crate::can::RxConfig::for_message(m.codec)
            .ok_or_else(|| FaultCheckError::Dbc(format!("cycle time of {}", m.codec.name())))?;
        let stale_ns = u64::from(stale_periods) * 10_000_000;
        cfg.stale_cycles = stale_ns.div_ceil(cfg.cycle_time_ns.max(1)).max(1) as u32;
        monitors.push(crate::can::RxMonitor::new(cfg));
    }
    for rec in records.iter().filter(|r| !r.error_frame) {
        let (id, ext) = (rec.frame.id(), rec.frame.is_extended());
        for (m, mon) in inputs.iter_mut().zip(monitors.iter_mut()) {
            let was = mon.is_valid();
            if m.is(id, ext) {
                let out = m.codec.decode(&rec.frame, &mut m.vals);
                mon.observe(rec.t_ns, &out);
            } else {
                mon.tick(rec.t_ns);
            }
            if was && !mon.is_valid() && rec.t_ns >= from_ns {
                return Ok(Some(rec.t_ns));
            }
        }
    }
    Ok(None)
}

/// The first anomalous or missing WHEEL_SPEEDS / VEHICLE_DYNAMICS frame at or after
/// `from_ns` less half a cycle (see [`Onset::FirstAnomaly`]).
fn first_anomaly(
    records: &[crate::can::LogRecord],
    dbc: &Dbc,
    from_ns: u64,
) -> Result<Option<u64>, FaultCheckError> {
    let mut inputs = [
        Msg::new(dbc, message::WHEEL_SPEEDS)?,
        Msg::new(dbc, message::VEHICLE_DYNAMICS)?,
    ];
    let mut watches = inputs.each_ref().map(|m| Watch {
        cycle_ns: u64::from(m.codec.cycle_time_ms().unwrap_or(10)) * 1_000_000,
        last_ns: None,
        last_counter: None,
        modulus: m.codec.counter_modulus().unwrap_or(0),
    });
    let start_ns = from_ns.saturating_sub(watches[0].cycle_ns.min(watches[1].cycle_ns) / 2);
    let mut onset: Option<u64> = None;
    let mut end_ns = 0;
    for rec in records.iter().filter(|r| !r.error_frame) {
        end_ns = end_ns.max(rec.t_ns);
        let (id, ext) = (rec.frame.id(), rec.frame.is_extended());
        for (m, w) in inputs.iter_mut().zip(watches.iter_mut()) {
            if m.is(id, ext) {
                let out = m.codec.decode(&rec.frame, &mut m.vals);
                let bad = !matches!(&out, Ok(i) if i.out_of_range.is_none());
                let counter = out.as_ref().ok().and_then(|i| i.counter);
                if let Some(o) = w.frame(rec.t_ns, bad, counter, start_ns) {
                    onset = Some(onset.map_or(o, |x| x.min(o)));
                }
            }
        }
    }
    // A stream that stopped for good shows no gap closed by a later frame.
    let silent = watches
        .iter()
        .filter_map(|w| w.silent_until(end_ns, start_ns))
        .min();
    Ok(match (onset, silent) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    })
}

/// The names of the bits set in `bits`, in bit order.
pub fn fault_names(bits: u16) -> Vec<&'static str> {
    (0..fault::NAMES.len())
        .filter(|&b| bits & (1 << b) != 0)
        .map(|b| fault::NAMES[b])
        .collect()
}

/// The log time of the emulator's start (its t = 0): it sends WHEEL_SPEEDS every cycle from
/// t = 0 on absolute deadlines, so frame k is due at t0 + k cycles and is logged at or after
/// that; t0 is the earliest `t_k - k cycles` over the first 100 frames (a late first frame,
/// as a process's first send often is, does not shift it).
pub fn plant_start_ns(log: impl BufRead, dbc: &Dbc) -> Option<u64> {
    let ws = dbc.message(message::WHEEL_SPEEDS)?;
    let cycle_ns = u64::from(ws.cycle_time_ms()?) * 1_000_000;
    LogReader::new(log)
        .filter_map(Result::ok)
        .filter(|r| !r.error_frame && r.frame.id() == ws.id())
        .take(100)
        .enumerate()
        .map(|(k, r)| r.t_ns.saturating_sub(k as u64 * cycle_ns))
        .min()
}

/// The first time after `after_ns` at which the emulator's `--log-csv` shows its actuator
/// released (column `released` = 1), given the emulator's start `t0_ns` on the log's clock.
pub fn first_release_ns(csv: impl BufRead, t0_ns: u64, after_ns: u64) -> Option<u64> {
    let mut lines = csv.lines().map_while(Result::ok);
    let header = lines.next()?;
    let cols: Vec<&str> = header.split(',').collect();
    let (it, ir) = (
        cols.iter().position(|c| *c == "t_s")?,
        cols.iter().position(|c| *c == "released")?,
    );
    lines.find_map(|l| {
        let f: Vec<&str> = l.split(',').collect();
        let t_s: f64 = f.get(it)?.parse().ok()?;
        let t = t0_ns + (t_s * 1e9).round() as u64;
        (t > after_ns && *f.get(ir)? == "1").then_some(t)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::LogWriter;

    const MS: u64 = 1_000_000;
    /// The synthetic runs start at this epoch time.
    const T0: u64 = 1_700_000_000_000_000_000;

    fn dbc() -> Dbc {
        Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).unwrap()
    }

    /// A synthetic run: what each stream does at time `t` (ms from T0), 0..`end_ms`.
    struct Run {
        end_ms: u64,
        /// Inputs: `None` = not sent, `Some(bad_crc)`.
        vd: fn(u64) -> Option<bool>,
        /// ACTUATOR_CMD (active, throttle, brake).
        act: fn(u64) -> (bool, f64, f64),
        /// IMCD_STATUS (state, bits), every 100 ms.
        status: fn(u64) -> (u8, u16),
    }

    fn log(run: &Run) -> Vec<u8> {
        let dbc = dbc();
        let mut w = LogWriter::new(Vec::new());
        let (ws, vd, act, st) = (
            dbc.message("WHEEL_SPEEDS").unwrap(),
            dbc.message("VEHICLE_DYNAMICS").unwrap(),
            dbc.message("ACTUATOR_CMD").unwrap(),
            dbc.message("IMCD_STATUS").unwrap(),
        );
        let (mut cw, mut cv, mut ca, mut cs) = (0u8, 0u8, 0u8, 0u8);
        for t in (0..run.end_ms).step_by(10) {
            let at = T0 + t * MS;
            let speeds: Vec<(&str, f64)> = signal::WHEEL_SPEED.iter().map(|s| (*s, 20.0)).collect();
            w.write_frame(at, "vcan0", &ws.encode_named(&speeds, cw).unwrap())
                .unwrap();
            cw = (cw + 1) % 16;
            if let Some(bad) = (run.vd)(t) {
                let mut f = vd
                    .encode_named(
                        &[
                            ("BRAKE_PRESSED", 0.0),
                            ("VEHICLE_SPEED", 20.0),
                            ("SLIP_RATIO", 0.0),
                            ("LONG_ACCEL", 0.0),
                        ],
                        cv,
                    )
                    .unwrap();
                if bad {
                    f.data_mut()[0] ^= 0xFF;
                }
                w.write_frame(at + 100_000, "vcan0", &f).unwrap();
                cv = (cv + 1) % 16;
            }
            let (a, thr, brk) = (run.act)(t);
            let f = act
                .encode_named(
                    &[
                        ("ACTIVE", f64::from(u8::from(a))),
                        ("THROTTLE_PCT", thr),
                        ("BRAKE_PCT", brk),
                    ],
                    ca,
                )
                .unwrap();
            w.write_frame(at + 500_000, "vcan0", &f).unwrap();
            ca = (ca + 1) % 16;
            if t % 100 == 0 {
                let (code, bits) = (run.status)(t);
                let f = st
                    .encode_named(
                        &[
                            ("STATE", f64::from(code)),
                            ("FAULT_BITS", f64::from(bits)),
                            ("LOOP_OVERRUNS", 0.0),
                            ("SPEED_ERROR", 0.0),
                            ("LOOP_LATENESS_US", 0.0),
                            ("TRACTION_REDUCTION_PCT", 0.0),
                            ("ACTIVE_STRUCTURE", 0.0),
                        ],
                        cs,
                    )
                    .unwrap();
                w.write_frame(at + 600_000, "vcan0", &f).unwrap();
                cs = (cs + 1) % 16;
            }
        }
        w.into_inner()
    }

    fn check(run: &Run, onset: Onset, from_ms: u64, engage_ms: Option<u64>) -> CaseResult {
        let spec = CaseSpec {
            from_ns: T0 + from_ms * MS,
            onset,
            engage_at_ns: engage_ms.map(|e| T0 + e * MS),
            reengage_within_ns: 1000 * MS,
            until_ns: u64::MAX,
        };
        check_log(&log(run)[..], "test", &dbc(), &spec).unwrap()
    }

    /// imcd's command: 5 % throttle while active, the safe command otherwise.
    fn engaged(active: bool) -> (bool, f64, f64) {
        (active, if active { 5.0 } else { 0.0 }, 0.0)
    }

    /// Engaged; VEHICLE_DYNAMICS stops at 5 s; safe from 5.08 s; fault status from 5.1 s;
    /// a fresh engage at 8 s is honoured at 8.1 s.
    fn stop_run() -> Run {
        Run {
            end_ms: 10_000,
            vd: |t| (!(5000..6000).contains(&t)).then_some(false),
            act: |t| engaged((1000..5080).contains(&t) || t >= 8100),
            status: |t| match t {
                0..=999 => (state::STANDBY, 0),
                1000..=5099 => (state::ACTIVE, 0),
                5100..=8099 => (state::FAULT, fault::STALE_INPUT),
                _ => (state::ACTIVE, 0),
            },
        }
    }

    #[test]
    fn a_missing_frame_is_the_onset_and_the_first_safe_command_ends_it() {
        let r = check(&stop_run(), Onset::FirstAnomaly, 5000, Some(8000));
        // The last VD frame went out at 4.9901 s; the missing one was due at 5.0001 s.
        assert_eq!(r.onset_ns, Some(T0 + 5000 * MS + 100_000));
        assert_eq!(r.safe_ns, Some(T0 + 5080 * MS + 500_000));
        assert!((r.latency_ms.unwrap() - 80.4).abs() < 1e-9, "{r:?}");
        assert!(r.engaged_before);
        assert_eq!(r.fault_names, vec!["STALE_INPUT"]);
        assert!(!r.active_without_request);
        assert_eq!(r.reengaged, Some(true));
    }

    #[test]
    fn a_bad_frame_is_the_onset() {
        let run = Run {
            vd: |t| Some((5000..5500).contains(&t)),
            ..stop_run()
        };
        let r = check(&run, Onset::FirstAnomaly, 5000, Some(8000));
        assert_eq!(r.onset_ns, Some(T0 + 5000 * MS + 100_000));
        // Looking from later finds the first bad frame from there.
        let r = check(&run, Onset::FirstAnomaly, 5200, Some(8000));
        assert_eq!(r.onset_ns, Some(T0 + 5200 * MS + 100_000));
    }

    #[test]
    fn no_safe_command_no_latency_and_an_unasked_reengage_is_seen() {
        let run = Run {
            act: |_| engaged(true),
            status: |t| match t {
                5100..=5999 => (state::FAULT, fault::STALE_INPUT),
                _ => (state::ACTIVE, 0),
            },
            ..stop_run()
        };
        let r = check(&run, Onset::FirstAnomaly, 5000, None);
        assert_eq!((r.safe_ns, r.latency_ms), (None, None));
        assert_eq!(r.reengaged, None);
        // Safe for a moment, then active again with no request.
        let run = Run {
            act: |t| engaged(!(5080..5200).contains(&t)),
            ..run
        };
        let r = check(&run, Onset::FirstAnomaly, 5000, Some(8000));
        assert!(r.active_without_request);
        assert!(!r.last_cmd_safe);
    }

    #[test]
    fn a_marker_onset_measures_the_release_ramp_and_the_last_frame() {
        // Braking 20 %; from 3 s the brake ramps down 2 % per frame, inactive.
        let ramp = Run {
            end_ms: 4000,
            vd: |_| Some(false),
            act: |t| match t {
                0..=2999 => (true, 0.0, 20.0),
                _ => (false, 0.0, (20.0 - 2.0 * ((t - 2990) / 10) as f64).max(0.0)),
            },
            status: |t| (if t < 3000 { state::ACTIVE } else { state::OFF }, 0),
        };
        let r = check(&ramp, Onset::Marker, 3000, None);
        assert_eq!(r.onset_ns, Some(T0 + 3000 * MS));
        assert_eq!(r.safe_ns, Some(T0 + 3000 * MS + 500_000));
        assert!((r.brake_at_onset_pct - 20.0).abs() < 1e-9);
        assert!((r.max_brake_fall_pct - 2.0).abs() < 1e-9, "{r:?}");
        assert!(r.last_cmd_safe);
        // A jump to no brake at once.
        let jump = Run {
            act: |t| {
                if t < 3000 {
                    (true, 0.0, 20.0)
                } else {
                    (false, 0.0, 0.0)
                }
            },
            ..ramp
        };
        let r = check(&jump, Onset::Marker, 3000, None);
        assert!((r.max_brake_fall_pct - 20.0).abs() < 1e-9, "{r:?}");
    }

    #[test]
    fn the_trip_onset_is_where_the_receive_rule_gives_up() {
        // VD CRC errors from 5 s: the rule trips on the third bad frame (bucket 15 > 10).
        let run = Run {
            vd: |t| Some((5000..5500).contains(&t)),
            ..stop_run()
        };
        let r = check(&run, Onset::Trip { stale_periods: 5 }, 5000, Some(8000));
        assert_eq!(r.onset_ns, Some(T0 + 5020 * MS + 100_000));
        // VD silent from 5 s: stale once no good frame for more than 5 periods (50 ms), seen
        // at the first frame after that (WHEEL_SPEEDS at 5.04 s is within; 5.05 s is not yet
        // past 4.9901 + 0.05; 5.06 s is).
        let r = check(
            &stop_run(),
            Onset::Trip { stale_periods: 5 },
            5000,
            Some(8000),
        );
        assert_eq!(r.onset_ns, Some(T0 + 5040 * MS + 500_000));
    }

    #[test]
    fn frames_after_the_window_are_not_judged() {
        // Never safe until a shutdown safe command at 9.5 s, after the emulator's end at 9 s.
        let run = Run {
            act: |t| engaged(t < 9500),
            status: |_| (state::ACTIVE, 0),
            ..stop_run()
        };
        let spec = |until_ns| CaseSpec {
            from_ns: T0 + 5000 * MS,
            onset: Onset::Marker,
            engage_at_ns: None,
            reengage_within_ns: 0,
            until_ns,
        };
        let whole = check_log(&log(&run)[..], "t", &dbc(), &spec(u64::MAX)).unwrap();
        assert_eq!(whole.safe_ns, Some(T0 + 9500 * MS + 500_000));
        let window = check_log(&log(&run)[..], "t", &dbc(), &spec(T0 + 9000 * MS)).unwrap();
        assert_eq!(window.safe_ns, None);
        assert!(tolerated(&window));
    }

    #[test]
    fn the_emulator_start_ignores_a_late_first_frame() {
        let mut text = log(&stop_run());
        // Delay the first WHEEL_SPEEDS frame by 40 ms: t0 stays where the schedule says.
        let first = String::from_utf8(text.clone()).unwrap();
        let line = first.lines().next().unwrap().to_string();
        let late = line.replacen("(1700000000.000000)", "(1700000000.040000)", 1);
        assert_ne!(late, line);
        text.splice(0..line.len(), late.bytes());
        assert_eq!(plant_start_ns(&text[..], &dbc()), Some(T0));
    }

    #[test]
    fn release_times_come_from_the_emulator_csv() {
        let csv = "t_s,u_cmd,released\n0.000,0,0\n1.000,0,0\n1.010,0,1\n1.020,0,1\n";
        assert_eq!(
            first_release_ns(csv.as_bytes(), T0, T0 + 500 * MS),
            Some(T0 + 1010 * MS)
        );
        assert_eq!(first_release_ns(csv.as_bytes(), T0, T0 + 2000 * MS), None);
        assert_eq!(first_release_ns("x,y\n".as_bytes(), T0, 0), None);
    }
}

/// BRAKE_PCT's resolution in the shipped DBC (`dbc/imcd.dbc`: 0.01 %).
const BRAKE_PCT_RESOLUTION: f64 = 0.01;

/// What a case must show to pass.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Expect {
    /// The safe command within this long of the onset, ms.
    pub bound_ms: f64,
    /// At least one of these fault bits reported (empty: any, or none).
    pub bits_any: u16,
    /// A fresh engage request was made: imcd must stay out of Active before it, and be
    /// Active again after it.
    pub fresh_engage: bool,
    /// Braking at the onset, the brake must fall by at most this much per frame (the brake
    /// rate times the period; a release ramp, not a jump), and the last frame must be the
    /// safe command.
    pub ramp_max_fall_pct: Option<f64>,
    /// The envelope's release: linear over this many frames (`safety.fault_periods`), never
    /// slower than the brake rate; so a fall of the onset's brake over `ramp_frames` per frame
    /// is a ramp too. 0 or 1: only the rate counts.
    pub ramp_frames: u32,
    /// The fault may also be ridden out: no safe command, no fault bit and imcd active
    /// throughout passes too (isolated losses, error-passive, foreign traffic).
    pub tolerate: bool,
}

/// True when imcd rode the fault out: never safe, no fault bit, active before it.
pub fn tolerated(r: &CaseResult) -> bool {
    r.safe_ns.is_none() && r.fault_bits == 0 && r.engaged_before
}

/// The verdict on one case: `Ok(())` or the reasons it failed, in words.
pub fn verdict(r: &CaseResult, measured_ms: Option<f64>, e: &Expect) -> Result<(), Vec<String>> {
    let mut why = Vec::new();
    if !r.engaged_before {
        let st = r.state_before.map_or("no status", |c| {
            ["off", "standby", "active", "fault"]
                .get(usize::from(c))
                .copied()
                .unwrap_or("unknown")
        });
        why.push(format!(
            "imcd was not active before the fault (state {st}: the run is void)"
        ));
    }
    if r.onset_ns.is_none() {
        why.push("the fault did not show in the log".into());
    }
    if e.tolerate && tolerated(r) {
        return if why.is_empty() { Ok(()) } else { Err(why) };
    }
    match measured_ms {
        None => why.push("no safe command after the fault".into()),
        Some(m) if m > e.bound_ms => why.push(format!("{m:.1} ms > bound {:.1} ms", e.bound_ms)),
        Some(_) => {}
    }
    if e.bits_any != 0 && r.fault_bits & e.bits_any == 0 {
        why.push(format!(
            "none of the fault bits {} reported",
            fault_names(e.bits_any).join("|")
        ));
    }
    if e.fresh_engage {
        if r.active_without_request {
            why.push("active again without a fresh request".into());
        }
        if r.reengaged != Some(true) {
            why.push("did not re-engage on a fresh request".into());
        }
    }
    if let Some(rate_step) = e.ramp_max_fall_pct {
        let linear = if e.ramp_frames > 1 {
            r.brake_at_onset_pct.max(r.peak_brake_after_onset_pct) / f64::from(e.ramp_frames)
        } else {
            0.0
        };
        // Each BRAKE_PCT on the bus is rounded to its resolution, so a difference of two may
        // exceed the envelope's step by one raw unit.
        let max = rate_step.max(linear) + BRAKE_PCT_RESOLUTION;
        if r.brake_at_onset_pct <= 0.0 {
            why.push("not braking when the fault began".into());
        }
        if r.max_brake_fall_pct > max + 1e-6 {
            why.push(format!(
                "brake fell {:.2} % in one frame (ramp allows {max:.2} %)",
                r.max_brake_fall_pct
            ));
        }
        if !r.last_cmd_safe {
            why.push("the last frame was not the safe command".into());
        }
    }
    if why.is_empty() {
        Ok(())
    } else {
        Err(why)
    }
}

/// The re-engage column: how imcd behaved after the fault.
pub fn reengage_word(r: &CaseResult, fresh_engage: bool) -> &'static str {
    match (fresh_engage, r.active_without_request, r.reengaged) {
        (_, true, _) => "re-engaged by itself",
        (false, false, _) => "n/a",
        (true, false, Some(true)) => "fresh request needed",
        (true, false, _) => "refused the request",
    }
}

/// Bits by name (`STALE_INPUT`, ...), `|`- or `,`-separated.
pub fn parse_fault_bits(s: &str) -> Result<u16, String> {
    let mut bits = 0;
    for name in s.split(['|', ',']).map(str::trim).filter(|n| !n.is_empty()) {
        let b = fault::NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| {
                format!(
                    "unknown fault bit {name:?}; known: {}",
                    fault::NAMES.join(", ")
                )
            })?;
        bits |= 1 << b;
    }
    Ok(bits)
}

#[cfg(test)]
mod verdict_tests {
    use super::*;

    fn good() -> CaseResult {
        CaseResult {
            engaged_before: true,
            onset_ns: Some(1),
            safe_ns: Some(2),
            latency_ms: Some(40.0),
            fault_bits: fault::STALE_INPUT,
            reengaged: Some(true),
            last_cmd_safe: true,
            brake_at_onset_pct: 10.0,
            max_brake_fall_pct: 2.0,
            ..CaseResult::default()
        }
    }

    #[test]
    fn the_envelopes_linear_release_is_a_ramp_and_a_jump_is_not() {
        // Braking 16.3 % at SIGTERM; the envelope releases over fault_periods = 3 frames.
        let e = Expect {
            bound_ms: 80.0,
            ramp_max_fall_pct: Some(2.0),
            ramp_frames: 3,
            ..Expect::default()
        };
        let linear = CaseResult {
            fault_bits: 0,
            brake_at_onset_pct: 16.3,
            max_brake_fall_pct: 16.3 / 3.0,
            ..good()
        };
        assert_eq!(verdict(&linear, Some(20.0), &e), Ok(()));
        let jump = CaseResult {
            max_brake_fall_pct: 16.3,
            ..linear.clone()
        };
        let why = verdict(&jump, Some(20.0), &e).unwrap_err();
        assert!(why[0].contains("brake fell 16.30 %"), "{why:?}");
        // Recorded on the bus: 16.2 % at the onset, the loop raised it to 16.23 % for a frame
        // before it saw the stop, then released by 16.23 / 3 = 5.41 % a frame (rounded).
        let raised = CaseResult {
            brake_at_onset_pct: 16.2,
            peak_brake_after_onset_pct: 16.23,
            max_brake_fall_pct: 5.41,
            ..linear.clone()
        };
        assert_eq!(verdict(&raised, Some(20.0), &e), Ok(()));
        // With only the rate allowed, the linear release is too fast.
        let rate_only = Expect {
            ramp_frames: 1,
            ..e.clone()
        };
        assert!(verdict(&linear, Some(20.0), &rate_only).is_err());
    }

    #[test]
    fn each_failure_is_named() {
        let e = Expect {
            bound_ms: 80.0,
            bits_any: fault::STALE_INPUT,
            fresh_engage: true,
            ramp_max_fall_pct: Some(2.0),
            ramp_frames: 1,
            tolerate: false,
        };
        assert_eq!(verdict(&good(), Some(40.0), &e), Ok(()));
        // Riding a fault out passes only where that is allowed.
        let rode = CaseResult {
            safe_ns: None,
            latency_ms: None,
            fault_bits: 0,
            last_cmd_safe: false,
            ..good()
        };
        let plain = Expect {
            bound_ms: 80.0,
            ..Expect::default()
        };
        assert!(verdict(&rode, None, &plain).is_err());
        let tol = Expect {
            tolerate: true,
            ..plain.clone()
        };
        assert_eq!(verdict(&rode, None, &tol), Ok(()));
        let flagged = CaseResult {
            fault_bits: fault::LOOP_OVERRUN,
            ..rode.clone()
        };
        assert!(verdict(&flagged, None, &tol).is_err());
        let fails = |r: CaseResult, m: Option<f64>, what: &str| {
            let w = verdict(&r, m, &e).unwrap_err().join("; ");
            assert!(w.contains(what), "{w}");
        };
        fails(good(), Some(80.5), "> bound 80.0 ms");
        fails(good(), None, "no safe command");
        fails(
            CaseResult {
                engaged_before: false,
                ..good()
            },
            Some(1.0),
            "not active before",
        );
        fails(
            CaseResult {
                fault_bits: fault::CRC,
                ..good()
            },
            Some(1.0),
            "STALE_INPUT",
        );
        fails(
            CaseResult {
                active_without_request: true,
                ..good()
            },
            Some(1.0),
            "without a fresh",
        );
        fails(
            CaseResult {
                reengaged: Some(false),
                ..good()
            },
            Some(1.0),
            "did not re-engage",
        );
        fails(
            CaseResult {
                max_brake_fall_pct: 10.0,
                ..good()
            },
            Some(1.0),
            "brake fell 10.00",
        );
        fails(
            CaseResult {
                last_cmd_safe: false,
                ..good()
            },
            Some(1.0),
            "last frame",
        );
        fails(
            CaseResult {
                brake_at_onset_pct: 0.0,
                ..good()
            },
            Some(1.0),
            "not braking",
        );
    }

    #[test]
    fn words_and_bit_names() {
        assert_eq!(reengage_word(&good(), true), "fresh request needed");
        assert_eq!(reengage_word(&good(), false), "n/a");
        let auto = CaseResult {
            active_without_request: true,
            ..good()
        };
        assert_eq!(reengage_word(&auto, true), "re-engaged by itself");
        let refused = CaseResult {
            reengaged: Some(false),
            ..good()
        };
        assert_eq!(reengage_word(&refused, true), "refused the request");
        assert_eq!(parse_fault_bits("STALE_INPUT|CRC"), Ok(3));
        assert_eq!(parse_fault_bits(""), Ok(0));
        assert!(parse_fault_bits("STALE")
            .unwrap_err()
            .contains("unknown fault bit"));
    }
}
