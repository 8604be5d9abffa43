//! Figures of a closed-loop run recorded on a bus, in the same terms as `imcctl sim`: the
//! set-point step and the disturbance are taken from the emulator's scenario, the response
//! from the candump log.

use serde::Serialize;

use crate::imc::simulate::{
    figures, DisturbanceKind, Scenario as SimScenario, SimFigures, SimOutput,
};
use crate::plant::scenario::{Disturbance, DriverEvent, Scenario};

use super::log_trace::LogFacts;
use super::trace::Trace;

/// The events of a scenario the figures are measured against.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Marks {
    /// The first set-speed change, s from the emulator's start.
    pub step_s: f64,
    /// The first step disturbance, s from the emulator's start, and its size and kind.
    pub disturbance: Option<(f64, f64, DisturbanceKind)>,
}

impl Marks {
    /// The marks of `s`: its first SetSpeed event, and its first input or output step.
    pub fn of(s: &Scenario) -> Option<Marks> {
        let step_s = s.driver.iter().find_map(|e| match e {
            DriverEvent::SetSpeed { at_s, .. } => Some(*at_s),
            _ => None,
        })?;
        let disturbance = s.disturbances.iter().find_map(|d| match d {
            Disturbance::InputStep { start_s, size, .. } => {
                Some((*start_s, *size, DisturbanceKind::Input))
            }
            Disturbance::OutputStep {
                start_s, size_mps, ..
            } => Some((*start_s, *size_mps, DisturbanceKind::Output)),
            _ => None,
        });
        Some(Marks {
            step_s,
            disturbance,
        })
    }
}

/// One run's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunSummary {
    /// Legend label.
    pub label: String,
    /// The set-point step size, m/s.
    pub step_mps: f64,
    /// The set point before the step, m/s.
    pub set_before_mps: f64,
    /// Where the step is in the trace, s.
    pub step_at_s: f64,
    /// The figures, measured from the step.
    pub figures: SimFigures,
    /// Fault bits imcd reported during the scenario (names).
    pub faults: Vec<&'static str>,
    /// Supervisor states in order, with their times (s from the emulator's start).
    pub states: Vec<(f64, &'static str)>,
    /// Frames in the log that failed their checks.
    pub bad_frames: u64,
}

const STATE_NAMES: [&str; 4] = ["off", "standby", "active", "fault"];

/// Where the set-point step is in a trace: the first sample whose set point differs from the
/// one before (both engaged). Returns (index, set point before, step size).
fn find_step(trace: &Trace) -> Option<(usize, f64, f64)> {
    (1..trace.len()).find_map(|k| {
        let (a, b) = (trace.r[k - 1], trace.r[k]);
        (a.is_finite() && b.is_finite() && a != b).then_some((k, a, b - a))
    })
}

/// Measures `trace` against `marks`. The step is located in the trace itself (where the set
/// speed on the bus changes), so the emulator's and the log's clocks need not agree; the
/// disturbance is placed the scenario's interval after it. None when the run never engaged
/// around a set-speed change.
pub fn summarise(
    label: &str,
    trace: &Trace,
    facts: &LogFacts,
    marks: &Marks,
    ts: f64,
    duration_s: f64,
) -> Option<RunSummary> {
    let (k_step, r0, step) = find_step(trace)?;
    let t_step = trace.t[k_step];
    let mut o = SimOutput::default();
    for k in k_step..trace.len() {
        let t = trace.t[k] - t_step;
        if t > duration_s - marks.step_s {
            break;
        }
        // Deviations from the set point before the step, as the simulation's are from rest.
        let r = if trace.r[k].is_finite() {
            trace.r[k] - r0
        } else {
            f64::NAN
        };
        o.t.push(t);
        o.r.push(r);
        o.y.push(trace.y[k] - r0);
        o.u.push(trace.u[k]);
        o.d.push(0.0);
    }
    let (d_t, d_size, kind) =
        marks
            .disturbance
            .unwrap_or((f64::INFINITY, 0.0, DisturbanceKind::None));
    let sc = SimScenario {
        duration_s: o.t.last().copied().unwrap_or(0.0),
        setpoint: step,
        disturbance: kind,
        disturbance_time_s: d_t - marks.step_s,
        disturbance_size: d_size,
        disturbance_end_s: None,
        u_min: None,
        u_max: None,
        delay_samples: 0,
        setpoint_shaping: None,
    };
    let names = crate::can::contract::fault::NAMES;
    // Faults within the scenario: when the emulator ends, its frames stop and imcd rightly
    // reports stale input; that is the end of the run, not a fault of it.
    let bits = facts
        .faults
        .iter()
        .filter(|(t, _)| *t <= duration_s)
        .fold(0u16, |a, (_, b)| a | b);
    let faults = (0..names.len())
        .filter(|b| bits & (1 << b) != 0)
        .map(|b| names[b])
        .collect();
    Some(RunSummary {
        label: label.to_string(),
        step_mps: step,
        set_before_mps: r0,
        step_at_s: t_step,
        figures: figures(&o, &sc, ts, false),
        faults,
        states: facts
            .states
            .iter()
            .filter(|(t, _)| *t <= duration_s)
            .map(|&(t, c)| (t, STATE_NAMES.get(c as usize).copied().unwrap_or("?")))
            .collect(),
        bad_frames: facts.bad_frames,
    })
}

impl std::fmt::Display for RunSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let g = &self.figures;
        let t =
            |x: Option<f64>| x.map_or("not within the run".to_string(), |x| format!("{x:.2} s"));
        writeln!(
            f,
            "{}: set-point step {:+.2} m/s",
            self.label, self.step_mps
        )?;
        writeln!(
            f,
            "  IAE {:.3} m, ISE {:.3} m^2/s (from the step to the end)",
            g.iae, g.ise
        )?;
        writeln!(
            f,
            "  overshoot {:.2} %, settling (2 %) {}",
            g.overshoot_pct,
            t(g.settling_time_s)
        )?;
        writeln!(
            f,
            "  after the disturbance: peak deviation {:.3} m/s, recovery (2 %) {}, IAE {:.3} m",
            g.disturbance_peak_mps,
            t(g.recovery_time_s),
            g.iae_after_disturbance
        )?;
        writeln!(f, "  peak |command| {:.3} plant units", g.u_peak)?;
        let states: Vec<String> = self
            .states
            .iter()
            .map(|(t, s)| format!("{s} at {t:.2} s"))
            .collect();
        writeln!(f, "  supervisor: {}", states.join(", "))?;
        writeln!(
            f,
            "  faults reported: {}",
            if self.faults.is_empty() {
                "none".to_string()
            } else {
                self.faults.join(", ")
            }
        )?;
        if self.bad_frames > 0 {
            writeln!(
                f,
                "  frames failing their checks in the log: {}",
                self.bad_frames
            )?;
        }
        Ok(())
    }
}
