//! Start-up checks of the DBC against the loop's setup, so a mismatch stops imcd before it
//! sends anything instead of failing on every tick:
//!
//! - every value the envelope can put in ACTUATOR_CMD (throttle 0..=`safety.throttle_max_pct`,
//!   brake 0..=`safety.brake_max_pct`, which covers the safe brake, ACTIVE 0 and 1) and in
//!   IMCD_STATUS (every supervisor state, every fault bit set, traction reduction 0..=100 %,
//!   every ACTIVE_STRUCTURE code)
//!   must be inside its signal's DBC range and raw field, integer codes exactly;
//! - every consumed message must carry an alive counter and a CRC, unless
//!   `bus.unprotected_messages` waives it;
//! - the staleness timeouts must be at least two cycles (`GenMsgCycleTime`) of each message they
//!   judge, so one late frame is not a fault.
//!
//! Messages or signals missing from the DBC are left to [`super::control_loop::ControlLoop::new`],
//! which names them.

use crate::can::{Dbc, MessageCodec, SignalCodec};
use crate::safety::FaultBits;

use super::control_loop::LoopSetup;
use super::signals;

/// What the DBC cannot do with this setup: the configuration key to change (or the message
/// mapping that points at the DBC) and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{reason}")]
pub struct DbcCheckError {
    /// The dotted configuration key.
    pub key: &'static str,
    /// What is wrong, naming the key, the message and the signal (the whole one-line message).
    pub reason: String,
}

/// A consumed message that runs without some of its checks, by `bus.unprotected_messages`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Waiver {
    /// The message.
    pub message: String,
    /// What it lacks: "alive counter", "CRC" or "alive counter and CRC".
    pub lacks: &'static str,
}

/// Runs every check; returns the waivers in use (to be logged as warnings).
pub fn check(dbc: &Dbc, setup: &LoopSetup) -> Result<Vec<Waiver>, DbcCheckError> {
    staleness(dbc, setup)?;
    let waivers = protection(dbc, setup)?;
    actuator(dbc, setup)?;
    status(dbc, setup)?;
    Ok(waivers)
}

fn period_ns(setup: &LoopSetup) -> u64 {
    ((setup.envelope.period_s * 1e9).round() as u64).max(1)
}

fn staleness(dbc: &Dbc, setup: &LoopSetup) -> Result<(), DbcCheckError> {
    let i = &setup.inputs;
    let period = period_ns(setup);
    for (key, stale_ns, names) in [
        (
            "bus.stale_periods",
            i.stale_after_ns,
            [&i.wheel_speeds, &i.vehicle_dynamics],
        ),
        (
            "bus.cruise_stale_periods",
            i.cruise_stale_after_ns,
            [&i.cruise, &i.cruise],
        ),
    ] {
        for name in names {
            let Some(cycle_ms) = dbc.message(name).and_then(MessageCodec::cycle_time_ms) else {
                continue;
            };
            let min_ns = 2 * u64::from(cycle_ms) * 1_000_000;
            if stale_ns < min_ns {
                return Err(DbcCheckError {
                    key,
                    reason: format!(
                        "{key} = {} ({} ms at {} Hz) is under two cycles of {name} (GenMsgCycleTime {cycle_ms} ms), so one late frame would be a fault: the minimum is {}",
                        stale_ns / period,
                        stale_ns as f64 / 1e6,
                        1e9 / period as f64,
                        min_ns.div_ceil(period)
                    ),
                });
            }
        }
    }
    Ok(())
}

fn protection(dbc: &Dbc, setup: &LoopSetup) -> Result<Vec<Waiver>, DbcCheckError> {
    let i = &setup.inputs;
    let mut waivers = Vec::new();
    for name in [&i.wheel_speeds, &i.vehicle_dynamics, &i.cruise] {
        let Some(m) = dbc.message(name) else { continue };
        if waivers.iter().any(|w: &Waiver| &w.message == name) {
            continue;
        }
        let lacks = match (m.counter_index().is_some(), m.crc_index().is_some()) {
            (true, true) => continue,
            (false, true) => "alive counter",
            (true, false) => "CRC",
            (false, false) => "alive counter and CRC",
        };
        if !i.unprotected_messages.contains(name) {
            return Err(DbcCheckError {
                key: "bus.unprotected_messages",
                reason: format!(
                    "bus.unprotected_messages: message {name} has no {lacks} in the DBC (SignalRole counter/crc, or signals named COUNTER/CRC); imcd checks both on every message it consumes: add them to the DBC, or list {name:?} in bus.unprotected_messages to run without"
                ),
            });
        }
        waivers.push(Waiver {
            message: name.clone(),
            lacks,
        });
    }
    Ok(waivers)
}

fn signal<'a>(m: &'a MessageCodec, name: &str) -> Option<&'a SignalCodec> {
    m.signal_index(name).map(|i| &m.signals()[i])
}

fn describe(m: &MessageCodec, s: &SignalCodec) -> String {
    let range = match s.range() {
        Some((lo, hi)) => format!("DBC range [{lo}, {hi}]"),
        None => "no DBC range".to_string(),
    };
    let (lo, hi) = s.raw_span();
    format!(
        "{}.{} ({range}, {} field holding [{}, {}])",
        m.name(),
        s.name(),
        s.field_description(),
        s.format_value(lo),
        s.format_value(hi)
    )
}

fn with_unit(s: &SignalCodec, value: f64) -> String {
    if s.unit().is_empty() {
        format!("{value}")
    } else {
        format!("{value} {}", s.unit())
    }
}

/// A configured limit must be encodable in the signal.
fn limit(
    m: &MessageCodec,
    s: &SignalCodec,
    key: &'static str,
    value: f64,
) -> Result<(), DbcCheckError> {
    if s.carries(value) {
        return Ok(());
    }
    Err(DbcCheckError {
        key,
        reason: format!(
            "{key} = {}, but {} cannot carry it",
            with_unit(s, value),
            describe(m, s)
        ),
    })
}

/// A value the loop always sends (not a configured limit) must be encodable; `key` is the
/// message mapping that chose this DBC message.
fn fixed(
    m: &MessageCodec,
    s: &SignalCodec,
    key: &'static str,
    what: &str,
    value: f64,
    exactly: bool,
) -> Result<(), DbcCheckError> {
    let ok = if exactly {
        s.carries_exactly(value)
    } else {
        s.carries(value)
    };
    if ok {
        return Ok(());
    }
    Err(DbcCheckError {
        key,
        reason: format!(
            "{key} = {:?}: {} cannot carry {what} {}{}",
            m.name(),
            describe(m, s),
            with_unit(s, value),
            if exactly { " exactly" } else { "" }
        ),
    })
}

fn actuator(dbc: &Dbc, setup: &LoopSetup) -> Result<(), DbcCheckError> {
    let Some(m) = dbc.message(&setup.actuator_message) else {
        return Ok(());
    };
    let e = &setup.envelope;
    let map = "bus.messages.actuator";
    if let Some(s) = signal(m, signals::THROTTLE_PCT) {
        fixed(m, s, map, "the safe command's throttle", 0.0, false)?;
        limit(m, s, "safety.throttle_max_pct", e.throttle_max_pct)?;
    }
    if let Some(s) = signal(m, signals::BRAKE_PCT) {
        fixed(m, s, map, "a released brake", 0.0, false)?;
        // The safe brake lies in 0..=brake_max_pct (validated with the config), and a signal
        // range is an interval: the two ends cover it.
        limit(m, s, "safety.brake_max_pct", e.brake_max_pct)?;
    }
    if let Some(s) = signal(m, signals::ACTIVE) {
        for v in [0.0, 1.0] {
            fixed(m, s, map, "the active flag", v, true)?;
        }
    }
    Ok(())
}

fn status(dbc: &Dbc, setup: &LoopSetup) -> Result<(), DbcCheckError> {
    let Some(m) = dbc.message(&setup.status_message) else {
        return Ok(());
    };
    let map = "bus.messages.status";
    if let Some(s) = signal(m, signals::STATE) {
        for code in 0..=3u8 {
            fixed(m, s, map, "supervisor state code", f64::from(code), true)?;
        }
    }
    if let Some(s) = signal(m, signals::FAULT_BITS) {
        // Every combination of bits can be reported (the status frame carries all bits seen
        // since the previous one).
        let all = FaultBits::FAULTS.bits()
            | FaultBits::BRAKE_PEDAL.bits()
            | FaultBits::STRUCTURE_REFUSED.bits();
        for bits in 0..=all {
            if !s.carries_exactly(f64::from(bits)) {
                return Err(DbcCheckError {
                    key: map,
                    reason: format!(
                        "{map} = {:?}: {} cannot carry every set of fault bits exactly (0..={all}; not {bits})",
                        m.name(),
                        describe(m, s)
                    ),
                });
            }
        }
    }
    if let Some(s) = signal(m, signals::ACTIVE_STRUCTURE) {
        for code in 0..=2u8 {
            fixed(m, s, map, "active structure code", f64::from(code), true)?;
        }
    }
    if let Some(s) = signal(m, signals::TRACTION_REDUCTION_PCT) {
        for v in [0.0, 100.0] {
            fixed(m, s, map, "traction reduction", v, false)?;
        }
    }
    Ok(())
}
