//! Bounds and consistency of every value, with its dotted key and unit in the message.

use super::{Config, ConfigError};

pub(super) fn validate(c: &Config) -> Result<(), ConfigError> {
    let b = &c.bus;
    interface(&b.interface)?;
    if b.dbc_path.as_os_str().is_empty() {
        return Err(ConfigError::invalid("bus.dbc_path", "must not be empty"));
    }
    int(
        "bus.stale_periods",
        b.stale_periods,
        1,
        1000,
        "loop periods",
    )?;
    int(
        "bus.cruise_stale_periods",
        b.cruise_stale_periods,
        1,
        10_000,
        "loop periods",
    )?;
    let m = &b.messages;
    for (key, name) in [
        ("bus.messages.wheel_speeds", &m.wheel_speeds),
        ("bus.messages.vehicle_dynamics", &m.vehicle_dynamics),
        ("bus.messages.cruise", &m.cruise),
        ("bus.messages.actuator", &m.actuator),
        ("bus.messages.status", &m.status),
    ] {
        dbc_name(key, name)?;
    }
    let consumed = [&m.wheel_speeds, &m.vehicle_dynamics, &m.cruise];
    for name in &b.unprotected_messages {
        dbc_name("bus.unprotected_messages", name)?;
        if !consumed.contains(&name) {
            return Err(ConfigError::invalid(
                "bus.unprotected_messages",
                format!(
                    "{name:?} is not a message imcd consumes (bus.messages: wheel_speeds = {:?}, vehicle_dynamics = {:?}, cruise = {:?})",
                    m.wheel_speeds, m.vehicle_dynamics, m.cruise
                ),
            ));
        }
    }

    let l = &c.run_loop;
    real("loop.rate_hz", l.rate_hz, 1.0, 1000.0, "Hz")?;
    if let Some(p) = l.sched_fifo_priority {
        int("loop.sched_fifo_priority", p, 1, 99, "")?;
    }
    int(
        "loop.overrun_window_periods",
        l.overrun_window_periods,
        1,
        100_000,
        "loop periods",
    )?;
    if l.overrun_limit >= l.overrun_window_periods {
        return Err(ConfigError::invalid(
            "loop.overrun_limit",
            format!(
                "{} must be below loop.overrun_window_periods = {} (or the loop can never be unhealthy)",
                l.overrun_limit, l.overrun_window_periods
            ),
        ));
    }

    let d = &c.control.design;
    positive("control.lambda", d.lambda, 1000.0, "s")?;
    positive("control.lambda_d", d.lambda_d, 1000.0, "s")?;
    int("control.order", d.order as u64, 1, 4, "")?;
    if let Some(n) = d.qd_order {
        int("control.qd_order", n as u64, 1, 10, "")?;
    }

    let a = &c.actuator;
    positive(
        "actuator.throttle_pct_per_unit",
        a.throttle_pct_per_unit,
        100.0,
        "%/unit",
    )?;
    positive(
        "actuator.brake_pct_per_unit",
        a.brake_pct_per_unit,
        100.0,
        "%/unit",
    )?;

    // The envelope checks its own limits; its period is the loop's.
    let mut envelope = c.safety;
    envelope.period_s = 1.0 / c.run_loop.rate_hz;
    if let Err(crate::safety::SafetyConfigError::OutOfRange {
        field,
        value,
        unit,
        min,
        max,
    }) = envelope.validate()
    {
        // The only bound that depends on another key: name it.
        let why = if field == "safe_brake_pct" {
            " (at most safety.brake_max_pct)"
        } else {
            ""
        };
        return Err(ConfigError::invalid(
            format!("safety.{field}"),
            format!("{value} {unit} is outside {min}..={max} {unit}{why}"),
        ));
    }

    // The shaper's limits: positive magnitudes (a zero jerk would never reach a target).
    let s = &c.setpoint;
    for (key, v) in [
        ("setpoint.accel_max_mps2", s.accel_max_mps2),
        ("setpoint.decel_max_mps2", s.decel_max_mps2),
    ] {
        positive(key, v, 20.0, "m/s^2")?;
    }
    positive("setpoint.jerk_max_mps3", s.jerk_max_mps3, 100.0, "m/s^3")?;

    let t = &c.telemetry;
    int(
        "telemetry.status_period_ms",
        t.status_period_ms,
        10,
        60_000,
        "ms",
    )?;
    int(
        "telemetry.loop_report_period_s",
        t.loop_report_period_s,
        0,
        86_400,
        "s",
    )?;
    Ok(())
}

/// Linux's rule for interface names (IFNAMSIZ - 1 bytes, no '/', ':' or whitespace).
fn interface(name: &str) -> Result<(), ConfigError> {
    let bad = name.is_empty()
        || name.len() > 15
        || name == "."
        || name == ".."
        || name
            .chars()
            .any(|c| c == '/' || c == ':' || c.is_whitespace());
    if bad {
        return Err(ConfigError::invalid(
            "bus.interface",
            format!(
                "{name:?} is not a network interface name (1..=15 bytes, no '/', ':' or spaces)"
            ),
        ));
    }
    Ok(())
}

/// A DBC identifier: C-like, as the DBC grammar requires of message names.
fn dbc_name(key: &str, name: &str) -> Result<(), ConfigError> {
    let mut chars = name.chars();
    let ok = chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !ok {
        return Err(ConfigError::invalid(
            key,
            format!("{name:?} is not a DBC message name (letters, digits, '_')"),
        ));
    }
    Ok(())
}

fn real(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        return Err(ConfigError::invalid(
            key,
            format!("{v} is outside {lo}..={hi} {unit}"),
        ));
    }
    Ok(())
}

/// `0 < v <= hi`: time constants and gains, where zero means a division by zero later.
fn positive(key: &str, v: f64, hi: f64, unit: &str) -> Result<(), ConfigError> {
    if !(v.is_finite() && v > 0.0 && v <= hi) {
        return Err(ConfigError::invalid(
            key,
            format!("{v} must be above 0 and at most {hi} {unit}"),
        ));
    }
    Ok(())
}

fn int(key: &str, v: impl Into<u64>, lo: u64, hi: u64, unit: &str) -> Result<(), ConfigError> {
    let v = v.into();
    if !(lo..=hi).contains(&v) {
        return Err(ConfigError::invalid(
            key,
            format!("{v} is outside {lo}..={hi} {unit}")
                .trim_end()
                .to_owned(),
        ));
    }
    Ok(())
}
