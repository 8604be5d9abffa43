//! Checks of a parsed scenario: ranges, times and combinations. Errors name the dotted key
//! with 1-based indices for arrays of tables (`fault[2].fraction`).

use super::{Disturbance, DriverEvent, Fault, PlantMode, Scenario, ScenarioError, TARGET_MESSAGES};
use crate::plant::error::PlantError;
use crate::plant::tyre::Burckhardt;

/// Largest speed the DBC's speed signals carry, m/s (SET_SPEED, VEHICLE_SPEED, wheel speeds).
pub const SPEED_MAX_MPS: f64 = 81.91;
/// Longest run, s (a day and a bit; guards against typos).
const DURATION_MAX_S: f64 = 100_000.0;

type R = Result<(), ScenarioError>;

fn bad(key: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::invalid(key, reason)
}

fn positive(key: &str, v: f64) -> R {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be a positive number, got {v}")))
    }
}

fn non_negative(key: &str, v: f64) -> R {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be a number >= 0, got {v}")))
    }
}

fn finite(key: &str, v: f64) -> R {
    if v.is_finite() {
        Ok(())
    } else {
        Err(bad(key, format!("must be a finite number, got {v}")))
    }
}

fn within(key: &str, v: f64, lo: f64, hi: f64) -> R {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(bad(key, format!("must lie in [{lo}, {hi}], got {v}")))
    }
}

pub(super) fn check(s: &Scenario) -> R {
    positive("duration_s", s.duration_s)?;
    if s.duration_s > DURATION_MAX_S {
        return Err(bad(
            "duration_s",
            format!(
                "{} s is longer than the {DURATION_MAX_S} s limit",
                s.duration_s
            ),
        ));
    }
    positive("v0_mps", s.v0_mps)?;
    within("v0_mps", s.v0_mps, 0.0, SPEED_MAX_MPS)?;
    timing(s)?;
    positive(
        "actuator.throttle_pct_per_unit",
        s.actuator.throttle_pct_per_unit,
    )?;
    positive("actuator.brake_pct_per_unit", s.actuator.brake_pct_per_unit)?;
    plant(s)?;
    non_negative("noise.speed_std_mps", s.noise.speed_std_mps)?;
    within("cruise.press_hold_s", s.cruise.press_hold_s, 0.0, 10.0)?;
    for (i, d) in s.disturbances.iter().enumerate() {
        disturbance(s, &format!("disturbance[{}]", i + 1), d)?;
    }
    for (i, p) in s.surface_patches.iter().enumerate() {
        let k = format!("surface_patch[{}]", i + 1);
        if s.plant.mode != PlantMode::Realistic {
            return Err(bad(k, "surface patches need plant.mode = \"realistic\""));
        }
        non_negative(&format!("{k}.start_s"), p.start_s)?;
        positive(&format!("{k}.duration_s"), p.duration_s)?;
        match (p.surface, p.burckhardt) {
            (Some(_), Some(_)) | (None, None) => {
                return Err(bad(k, "give exactly one of `surface` and `burckhardt`"))
            }
            (None, Some([c1, c2, c3])) => Burckhardt { c1, c2, c3 }
                .validate()
                .map_err(|r| bad(format!("{k}.burckhardt"), r))?,
            (Some(_), None) => {}
        }
    }
    for (i, f) in s.faults.iter().enumerate() {
        fault(&format!("fault[{}]", i + 1), f)?;
    }
    driver(s)
}

fn timing(s: &Scenario) -> R {
    let t = &s.timing;
    within(
        "timing.internal_rate_hz",
        t.internal_rate_hz,
        1.0,
        100_000.0,
    )?;
    within(
        "timing.output_rate_hz",
        t.output_rate_hz,
        0.1,
        t.internal_rate_hz,
    )?;
    within("timing.cruise_rate_hz", t.cruise_rate_hz, 0.1, 1000.0)?;
    within(
        "timing.actuator_timeout_ms",
        t.actuator_timeout_ms,
        0.001,
        60_000.0,
    )?;
    let dt = s.internal_step_ns();
    let out = s.output_period_ns();
    if !out.is_multiple_of(dt) {
        return Err(bad(
            "timing.output_rate_hz",
            format!(
                "the output period ({out} ns) must be a whole number of internal steps ({dt} ns)"
            ),
        ));
    }
    Ok(())
}

fn plant(s: &Scenario) -> R {
    let p = &s.plant;
    for (k, v) in [("plant.num", &p.num), ("plant.den", &p.den)] {
        if v.is_empty() {
            return Err(bad(k, "needs at least one coefficient"));
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(bad(k, format!("coefficient {x} is not finite")));
        }
    }
    let g = crate::lti::Tf::from_descending(&p.num, &p.den)
        .map_err(|e| bad("plant.den", e.to_string()))?;
    if !g.is_proper() {
        return Err(bad(
            "plant.num",
            "G(s) must be proper (numerator degree at most the denominator's)",
        ));
    }
    match (s.plant.mode, &p.realistic) {
        (PlantMode::Linear, Some(_)) => Err(bad(
            "plant.realistic",
            "vehicle parameters are only used with plant.mode = \"realistic\"",
        )),
        (PlantMode::Realistic, r) => {
            if !g.is_strictly_proper() {
                return Err(bad(
                    "plant.num",
                    "the realistic mode needs a strictly proper G(s)",
                ));
            }
            let params = r.clone().unwrap_or_default();
            params.validate().map_err(|e| match e {
                PlantError::Parameter { name, reason } => bad(name, reason),
                other => bad("plant.realistic", other.to_string()),
            })
        }
        (PlantMode::Linear, None) => Ok(()),
    }
}

fn window(k: &str, s: &Scenario, start_s: f64, end_s: Option<f64>) -> R {
    non_negative(&format!("{k}.start_s"), start_s)?;
    if let Some(e) = end_s {
        finite(&format!("{k}.end_s"), e)?;
        if e <= start_s {
            return Err(bad(
                format!("{k}.end_s"),
                format!("{e} s is not after start_s ({start_s} s)"),
            ));
        }
    }
    if start_s >= s.duration_s {
        return Err(bad(
            format!("{k}.start_s"),
            format!("{start_s} s is not within the run ({} s)", s.duration_s),
        ));
    }
    Ok(())
}

fn disturbance(s: &Scenario, k: &str, d: &Disturbance) -> R {
    let realistic = s.plant.mode == PlantMode::Realistic;
    match d {
        Disturbance::InputStep {
            start_s,
            end_s,
            size,
        } => {
            window(k, s, *start_s, *end_s)?;
            finite(&format!("{k}.size"), *size)
        }
        Disturbance::OutputStep {
            start_s,
            end_s,
            size_mps,
        } => {
            window(k, s, *start_s, *end_s)?;
            finite(&format!("{k}.size_mps"), *size_mps)
        }
        Disturbance::InputSine {
            start_s,
            end_s,
            amplitude,
            freq_hz,
        } => {
            window(k, s, *start_s, *end_s)?;
            finite(&format!("{k}.amplitude"), *amplitude)?;
            positive(&format!("{k}.freq_hz"), *freq_hz)
        }
        Disturbance::GradeStep {
            start_s,
            end_s,
            grade_pct,
        } => {
            if !realistic {
                return Err(bad(
                    format!("{k}.kind"),
                    "grade disturbances need plant.mode = \"realistic\" (use input-step or input-sine in linear mode)",
                ));
            }
            window(k, s, *start_s, *end_s)?;
            within(&format!("{k}.grade_pct"), *grade_pct, -50.0, 50.0)
        }
        Disturbance::GradeSine {
            start_s,
            end_s,
            amplitude_pct,
            freq_hz,
        } => {
            if !realistic {
                return Err(bad(
                    format!("{k}.kind"),
                    "grade disturbances need plant.mode = \"realistic\" (use input-step or input-sine in linear mode)",
                ));
            }
            window(k, s, *start_s, *end_s)?;
            within(&format!("{k}.amplitude_pct"), *amplitude_pct, 0.0, 50.0)?;
            positive(&format!("{k}.freq_hz"), *freq_hz)
        }
    }
}

fn fault(k: &str, f: &Fault) -> R {
    let (start, duration) = f.window_s();
    non_negative(&format!("{k}.start_s"), start)?;
    positive(&format!("{k}.duration_s"), duration)?;
    if let Some(m) = f.message() {
        if m != "all" && !TARGET_MESSAGES.contains(&m) {
            return Err(bad(
                format!("{k}.message"),
                format!(
                    "unknown message {m:?}; expected \"all\" or one of {}",
                    TARGET_MESSAGES.join(", ")
                ),
            ));
        }
    }
    match f {
        Fault::Drop { fraction, .. } => within(&format!("{k}.fraction"), *fraction, 0.0, 1.0),
        Fault::JumpCounter { step, .. } if !(2..=15).contains(step) => Err(bad(
            format!("{k}.step"),
            format!("a jump advances the 4-bit counter by 2..=15, got {step}"),
        )),
        Fault::RawValue { message, .. } if message == "all" => Err(bad(
            format!("{k}.message"),
            "raw-value names one message (the one carrying the signal), not \"all\"",
        )),
        Fault::WrongDlc { dlc: Some(d), .. } if *d > 8 => Err(bad(
            format!("{k}.dlc"),
            format!("classic CAN carries 0..=8 bytes, got {d}"),
        )),
        Fault::Delay { delay_ms, .. } => {
            within(&format!("{k}.delay_ms"), *delay_ms, 0.001, 10_000.0)
        }
        Fault::ForeignSender {
            throttle_pct,
            brake_pct,
            rate_hz,
            ..
        } => {
            within(&format!("{k}.throttle_pct"), *throttle_pct, 0.0, 100.0)?;
            within(&format!("{k}.brake_pct"), *brake_pct, 0.0, 100.0)?;
            within(&format!("{k}.rate_hz"), *rate_hz, 0.1, 1000.0)
        }
        _ => Ok(()),
    }
}

fn driver(s: &Scenario) -> R {
    let min_gap_s = s.cruise.press_hold_s + 1.0 / s.timing.cruise_rate_hz;
    let mut last_at = 0.0;
    let mut last_press: Option<f64> = None;
    let mut engaged_before = false;
    for (i, e) in s.driver.iter().enumerate() {
        let k = format!("driver[{}]", i + 1);
        let at = e.at_s();
        non_negative(&format!("{k}.at_s"), at)?;
        if at >= s.duration_s {
            return Err(bad(
                format!("{k}.at_s"),
                format!("{at} s is not within the run ({} s)", s.duration_s),
            ));
        }
        if at < last_at {
            return Err(bad(
                format!("{k}.at_s"),
                format!(
                    "{at} s is before the previous event ({last_at} s); list events in time order"
                ),
            ));
        }
        last_at = at;
        if e.is_press() {
            if let Some(p) = last_press {
                if at < p + min_gap_s - 1e-9 {
                    return Err(bad(
                        format!("{k}.at_s"),
                        format!(
                            "{at} s is within {min_gap_s:.3} s (press_hold_s + one cruise period) of the previous press at {p} s, so imcd would not see a new press"
                        ),
                    ));
                }
            }
            last_press = Some(at);
        }
        match e {
            DriverEvent::Engage { set_speed_mps, .. } => {
                if let Some(v) = set_speed_mps {
                    within(&format!("{k}.set_speed_mps"), *v, 0.0, SPEED_MAX_MPS)?;
                }
                engaged_before = true;
            }
            DriverEvent::SetSpeed {
                set_speed_mps,
                delta_mps,
                ..
            } => match (set_speed_mps, delta_mps) {
                (Some(v), None) => within(&format!("{k}.set_speed_mps"), *v, 0.0, SPEED_MAX_MPS)?,
                (None, Some(d)) => {
                    finite(&format!("{k}.delta_mps"), *d)?;
                    if !engaged_before {
                        return Err(bad(
                            format!("{k}.delta_mps"),
                            "a relative set-speed change needs an earlier engage",
                        ));
                    }
                }
                _ => {
                    return Err(bad(
                        k,
                        "set-speed needs exactly one of `set_speed_mps` and `delta_mps`",
                    ))
                }
            },
            DriverEvent::Cancel { .. } => {}
            DriverEvent::BrakePress {
                duration_s, effort, ..
            } => {
                positive(&format!("{k}.duration_s"), *duration_s)?;
                non_negative(&format!("{k}.effort"), *effort)?;
            }
        }
    }
    Ok(())
}
