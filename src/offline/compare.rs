//! A run recorded on a bus against the simulation of the same design: how far the measured
//! speed is from `imc::simulate`'s, sample by sample, from the set-point step on.

use serde::Serialize;

use crate::imc::simulate::{simulate, DisturbanceKind, Scenario as SimScenario};
use crate::imc::{Design, DesignError};

use super::summary::Marks;
use super::trace::Trace;

/// How far a recorded trace is from the simulation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// Samples compared.
    pub samples: usize,
    /// max |y_recorded - y_sim|, m/s.
    pub max_abs_error_mps: f64,
    /// Where it is, s after the step.
    pub at_s: f64,
    /// Root mean square of the difference, m/s.
    pub rms_error_mps: f64,
}

/// Compares `trace` (absolute speeds) with the simulation of `design` stepping by `step_mps`
/// at `step_at_s` (trace time) from `v_before_mps`, with the scenario's disturbance placed as
/// far after the step as `marks` says, over `window_s` seconds after the step.
/// `delay_samples` models the bus's transport delay; `shaping` is the daemon's `[setpoint]`
/// when it shaped the step (`None`: the step reached the controller as a step).
#[allow(clippy::too_many_arguments)]
pub fn compare(
    trace: &Trace,
    design: &Design,
    marks: &Marks,
    step_at_s: f64,
    step_mps: f64,
    v_before_mps: f64,
    window_s: f64,
    delay_samples: usize,
    shaping: Option<crate::imc::setpoint::SetpointConfig>,
) -> Result<Comparison, DesignError> {
    let (d_t, d_size, kind) =
        marks
            .disturbance
            .unwrap_or((f64::INFINITY, 0.0, DisturbanceKind::None));
    let sc = SimScenario {
        duration_s: window_s,
        setpoint: step_mps,
        disturbance: kind,
        disturbance_time_s: d_t - marks.step_s,
        disturbance_size: d_size,
        disturbance_end_s: None,
        u_min: None,
        u_max: None,
        delay_samples,
        setpoint_shaping: shaping,
    };
    let (sim, _) = simulate(design, &sc)?;
    let ts = design.period_s();
    let (mut n, mut max, mut at, mut sq) = (0usize, 0.0_f64, 0.0, 0.0);
    for k in 0..trace.len() {
        let t = trace.t[k] - step_at_s;
        if !(0.0..=window_s).contains(&t) {
            continue;
        }
        // The simulation's sample at or before t (it holds between samples).
        let j = ((t / ts).floor() as usize).min(sim.y.len().saturating_sub(1));
        let e = (trace.y[k] - v_before_mps) - sim.y[j];
        n += 1;
        sq += e * e;
        if e.abs() > max {
            max = e.abs();
            at = t;
        }
    }
    Ok(Comparison {
        samples: n,
        max_abs_error_mps: max,
        at_s: at,
        rms_error_mps: if n > 0 {
            (sq / n as f64).sqrt()
        } else {
            f64::NAN
        },
    })
}

/// How far one run's commands are from another's (e.g. a HIL replay against the recording).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CommandDiff {
    /// Samples compared (VEHICLE_DYNAMICS frames present in both, matched by time).
    pub samples: usize,
    /// max |u_a - u_b|, plant units.
    pub max_abs_error: f64,
    /// Where, s from the first sample.
    pub at_s: f64,
    /// RMS difference, plant units.
    pub rms_error: f64,
    /// Samples differing by more than the tolerance.
    pub over_tolerance: usize,
}

/// Compares the command traces of `a` and `b` sample by sample (nearest sample in time of `b`
/// for each of `a`, within half a sample period `half_period_s`).
pub fn compare_commands(a: &Trace, b: &Trace, half_period_s: f64, tolerance: f64) -> CommandDiff {
    let (mut n, mut max, mut at, mut sq, mut over) = (0usize, 0.0_f64, 0.0, 0.0, 0usize);
    let mut j = 0;
    for k in 0..a.len() {
        let t = a.t[k];
        while j + 1 < b.len() && (b.t[j + 1] - t).abs() <= (b.t[j] - t).abs() {
            j += 1;
        }
        if b.is_empty() || (b.t[j] - t).abs() > half_period_s {
            continue;
        }
        let e = a.u[k] - b.u[j];
        if !e.is_finite() {
            continue;
        }
        n += 1;
        sq += e * e;
        if e.abs() > tolerance {
            over += 1;
        }
        if e.abs() > max {
            max = e.abs();
            at = t;
        }
    }
    CommandDiff {
        samples: n,
        max_abs_error: max,
        at_s: at,
        rms_error: if n > 0 {
            (sq / n as f64).sqrt()
        } else {
            f64::NAN
        },
        over_tolerance: over,
    }
}
