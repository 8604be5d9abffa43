//! The live monitor's pure part (`imcctl monitor`): received frames in, a text snapshot out.
//!
//! Feed every frame with its receive time ([`Monitor::observe`]); [`Monitor::render`] at any
//! time prints imcd's state, the controller structure in control, set and measured speed, speed error, command, fault bits, loop
//! lateness, and for each message imcd consumes its age and validity. Validity is judged the
//! way the bus layer judges it ([`RxMonitor`] with the DBC's cycle time and counter, default
//! parameters): CRC, length, range, alive counter and staleness. No I/O and no clock: the
//! caller passes the times, so scripted frames give known text.

use std::fmt::Write as _;

use crate::can::contract::message;
use crate::can::{Dbc, MessageCodec, Received, RxConfig, RxEvent, RxMonitor};
use crate::safety::{FaultBits, State};

/// Why a [`Monitor`] cannot be built from a DBC.
#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    /// The DBC lacks a message the monitor reads.
    #[error("the DBC has no message {0}")]
    MissingMessage(&'static str),
    /// A message lacks a signal the monitor reads.
    #[error("the DBC's {message} has no signal {signal}")]
    MissingSignal {
        /// The message.
        message: &'static str,
        /// The signal.
        signal: &'static str,
    },
    /// A consumed message has no `GenMsgCycleTime`, so staleness cannot be judged.
    #[error("the DBC gives {0} no GenMsgCycleTime")]
    NoCycleTime(&'static str),
}

/// The messages imcd consumes, in display order.
const CONSUMED: [&str; 3] = [
    message::CRUISE_CMD,
    message::WHEEL_SPEEDS,
    message::VEHICLE_DYNAMICS,
];

/// One decoded message with the indices of the signals read from it.
struct Decoder {
    codec: MessageCodec,
    values: Vec<f64>,
}

impl Decoder {
    fn new(dbc: &Dbc, name: &'static str) -> Result<Self, MonitorError> {
        let codec = dbc
            .message(name)
            .ok_or(MonitorError::MissingMessage(name))?
            .clone();
        let values = vec![0.0; codec.signals().len()];
        Ok(Decoder { codec, values })
    }

    fn index(&self, message: &'static str, signal: &'static str) -> Result<usize, MonitorError> {
        self.codec
            .signal_index(signal)
            .ok_or(MonitorError::MissingSignal { message, signal })
    }

    fn matches(&self, rx: &Received) -> bool {
        rx.frame.id() == self.codec.id() && rx.frame.is_extended() == self.codec.is_extended()
    }
}

/// One consumed message's stream.
struct Stream {
    name: &'static str,
    dec: Decoder,
    rx: RxMonitor,
    last_ns: Option<u64>,
    last_event: Option<RxEvent>,
}

/// The last good `IMCD_STATUS`.
#[derive(Clone, Copy)]
struct Status {
    t_ns: u64,
    state: u8,
    /// ACTIVE_STRUCTURE, when the DBC has it.
    structure: Option<u8>,
    fault_bits: u16,
    speed_error_mps: f64,
    lateness_us: f64,
    overruns: f64,
}

/// The last good `ACTUATOR_CMD`.
#[derive(Clone, Copy)]
struct Command {
    active: bool,
    throttle_pct: f64,
    brake_pct: f64,
}

/// Signal indices of imcd's own messages and the consumed ones the monitor shows.
struct Indices {
    state: usize,
    /// Optional: a DBC from before ACTIVE_STRUCTURE still shows the rest.
    structure: Option<usize>,
    faults: usize,
    error: usize,
    lateness: usize,
    overruns: usize,
    active: usize,
    throttle: usize,
    brake: usize,
    set_speed: usize,
    vehicle_speed: usize,
}

/// What the bus showed so far; see the module documentation.
pub struct Monitor {
    status_dec: Decoder,
    actuator_dec: Decoder,
    streams: Vec<Stream>,
    idx: Indices,
    status: Option<Status>,
    command: Option<Command>,
    set_speed_mps: Option<f64>,
    vehicle_speed_mps: Option<f64>,
    frames: u64,
}

impl Monitor {
    /// A monitor for the messages of `dbc` (the contract of `dbc/imcd.dbc`).
    pub fn new(dbc: &Dbc) -> Result<Self, MonitorError> {
        let status_dec = Decoder::new(dbc, message::IMCD_STATUS)?;
        let actuator_dec = Decoder::new(dbc, message::ACTUATOR_CMD)?;
        let mut streams = Vec::new();
        for name in CONSUMED {
            let dec = Decoder::new(dbc, name)?;
            let cfg = RxConfig::for_message(&dec.codec).ok_or(MonitorError::NoCycleTime(name))?;
            streams.push(Stream {
                name,
                dec,
                rx: RxMonitor::new(cfg),
                last_ns: None,
                last_event: None,
            });
        }
        let (s, a) = (message::IMCD_STATUS, message::ACTUATOR_CMD);
        let idx = Indices {
            state: status_dec.index(s, "STATE")?,
            structure: status_dec.codec.signal_index("ACTIVE_STRUCTURE"),
            faults: status_dec.index(s, "FAULT_BITS")?,
            error: status_dec.index(s, "SPEED_ERROR")?,
            lateness: status_dec.index(s, "LOOP_LATENESS_US")?,
            overruns: status_dec.index(s, "LOOP_OVERRUNS")?,
            active: actuator_dec.index(a, "ACTIVE")?,
            throttle: actuator_dec.index(a, "THROTTLE_PCT")?,
            brake: actuator_dec.index(a, "BRAKE_PCT")?,
            set_speed: streams[0].dec.index(message::CRUISE_CMD, "SET_SPEED")?,
            vehicle_speed: streams[2]
                .dec
                .index(message::VEHICLE_DYNAMICS, "VEHICLE_SPEED")?,
        };
        Ok(Monitor {
            status_dec,
            actuator_dec,
            streams,
            idx,
            status: None,
            command: None,
            set_speed_mps: None,
            vehicle_speed_mps: None,
            frames: 0,
        })
    }

    /// Takes one received frame (any identifier: others are ignored).
    pub fn observe(&mut self, rx: &Received) {
        self.frames += 1;
        let idx = &self.idx;
        if self.status_dec.matches(rx) {
            let d = &mut self.status_dec;
            // Only frames that pass their CRC are believed: a corrupt status shows nothing.
            if d.codec.decode(&rx.frame, &mut d.values).is_ok() {
                self.status = Some(Status {
                    t_ns: rx.t_ns,
                    state: d.values[idx.state] as u8,
                    structure: idx.structure.map(|i| d.values[i] as u8),
                    fault_bits: d.values[idx.faults] as u16,
                    speed_error_mps: d.values[idx.error],
                    lateness_us: d.values[idx.lateness],
                    overruns: d.values[idx.overruns],
                });
            }
            return;
        }
        if self.actuator_dec.matches(rx) {
            let d = &mut self.actuator_dec;
            if d.codec.decode(&rx.frame, &mut d.values).is_ok() {
                self.command = Some(Command {
                    active: d.values[idx.active] != 0.0,
                    throttle_pct: d.values[idx.throttle],
                    brake_pct: d.values[idx.brake],
                });
            }
            return;
        }
        for s in self.streams.iter_mut() {
            if !s.dec.matches(rx) {
                continue;
            }
            let outcome = s.dec.codec.decode(&rx.frame, &mut s.dec.values);
            let event = s.rx.observe(rx.t_ns, &outcome);
            s.last_ns = Some(rx.t_ns);
            s.last_event = Some(event);
            if outcome.is_ok() {
                match s.name {
                    message::CRUISE_CMD => {
                        self.set_speed_mps = Some(s.dec.values[idx.set_speed]);
                    }
                    message::VEHICLE_DYNAMICS => {
                        self.vehicle_speed_mps = Some(s.dec.values[idx.vehicle_speed]);
                    }
                    _ => {}
                }
            }
            return;
        }
    }

    /// Frames taken so far (of any identifier).
    pub fn frames_seen(&self) -> u64 {
        self.frames
    }

    /// True once a good status frame and a frame of each consumed message have arrived.
    pub fn complete(&self) -> bool {
        self.status.is_some() && self.streams.iter().all(|s| s.last_ns.is_some())
    }

    /// The snapshot at `now_ns` (same clock as the frames' times). Advances the validity
    /// checks to `now_ns`, so a message that stopped shows stale.
    pub fn render(&mut self, now_ns: u64) -> String {
        let mut out = String::new();
        let age = |t: u64| now_ns.saturating_sub(t) as f64 / 1e9;
        match &self.status {
            None => out.push_str("status       none received\n"),
            Some(s) => {
                let state = state_name(s.state);
                let _ = writeln!(
                    out,
                    "state        {state} (status {:.3} s ago)",
                    age(s.t_ns)
                );
            }
        }
        let structure = match self.status.map(|s| s.structure) {
            None | Some(None) => "-".to_string(),
            Some(Some(code)) => structure_name(code),
        };
        let _ = writeln!(out, "structure    {structure}");
        let speed = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2} m/s"));
        let _ = writeln!(out, "set speed    {}", speed(self.set_speed_mps));
        let _ = writeln!(out, "speed        {}", speed(self.vehicle_speed_mps));
        if let Some(s) = &self.status {
            let _ = writeln!(out, "error        {:+.2} m/s", s.speed_error_mps);
        } else {
            out.push_str("error        -\n");
        }
        match &self.command {
            None => out.push_str("command      -\n"),
            Some(c) => {
                let what = if c.throttle_pct > 0.0 {
                    format!("throttle {:.2} %", c.throttle_pct)
                } else if c.brake_pct > 0.0 {
                    format!("brake {:.2} %", c.brake_pct)
                } else {
                    "none".to_string()
                };
                let active = if c.active { "active" } else { "inactive" };
                let _ = writeln!(out, "command      {what} ({active})");
            }
        }
        if let Some(s) = &self.status {
            let names = FaultBits::from_bits_truncate(s.fault_bits);
            let reserved = s.fault_bits & !names.bits();
            let _ = write!(out, "faults       {names}");
            if reserved != 0 {
                let _ = write!(out, " (reserved bits {reserved:#06x})");
            }
            out.push('\n');
            let _ = writeln!(
                out,
                "lateness     {:.0} us (overruns {:.0})",
                s.lateness_us, s.overruns
            );
        } else {
            out.push_str("faults       -\nlateness     -\n");
        }
        let _ = writeln!(out, "{:<18} {:>9}  {:<7}  last", "message", "age", "valid");
        for s in &mut self.streams {
            let valid = s.rx.tick(now_ns);
            let (age_txt, last) = match (s.last_ns, s.last_event) {
                (Some(t), Some(e)) => (format!("{:.3} s", age(t)), e.as_str()),
                _ => ("-".to_string(), "never seen"),
            };
            let verdict = if valid {
                "yes"
            } else if s.rx.is_stale() {
                "stale"
            } else {
                "no"
            };
            let _ = writeln!(out, "{:<18} {age_txt:>9}  {verdict:<7}  {last}", s.name);
        }
        out
    }
}

/// ACTIVE_STRUCTURE's meaning, or the raw code when the DBC allows one imcd never sends.
fn structure_name(code: u8) -> String {
    use crate::can::contract::active_structure as a;
    match code {
        a::NONE => "none".to_string(),
        a::ONE_DOF => "1-DOF".to_string(),
        a::TWO_DOF => "2-DOF".to_string(),
        _ => format!("unknown ({code})"),
    }
}

/// The state's name as imcd prints it, or the raw code when the DBC allows one imcd never sends.
fn state_name(code: u8) -> String {
    let state = [State::Off, State::Standby, State::Active, State::Fault]
        .into_iter()
        .find(|s| s.code() == code);
    match state {
        Some(s) => s.to_string(),
        None => format!("unknown ({code})"),
    }
}

#[cfg(test)]
#[path = "monitor_tests.rs"]
mod tests;
