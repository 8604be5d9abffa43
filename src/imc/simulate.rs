//! Closed-loop simulation of a design at its sample rate, with the design's plant in the
//! loop: the same discrete [`Controller`] the daemon runs, against the plant discretised by
//! exact zero-order hold (exact at the sample instants, since the command is held between
//! samples). Used by `imcctl sim`, by the design report and by the tests.

use serde::Serialize;

use super::controller::Controller;
use super::design::Design;
use super::setpoint::{SetpointConfig, Shaper};
use super::DesignError;
use crate::lti::{c2d_zoh, Ss};

/// Where the disturbance enters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisturbanceKind {
    /// Added to the command at the plant input (a load: a hill, a headwind). Plant units.
    Input,
    /// Added to the measured speed. m/s.
    Output,
    /// None.
    None,
}

/// A simulation scenario: a set-point step at t = 0 and a disturbance step later.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Scenario {
    /// Length, s.
    pub duration_s: f64,
    /// Set-point step size, m/s.
    pub setpoint: f64,
    /// Disturbance entry point.
    pub disturbance: DisturbanceKind,
    /// Disturbance step time, s.
    pub disturbance_time_s: f64,
    /// Disturbance step size (plant units at the input, m/s at the output).
    pub disturbance_size: f64,
    /// When the disturbance ends, s (None: it stays): a pulse from `disturbance_time_s`.
    pub disturbance_end_s: Option<f64>,
    /// Lower clamp on the applied command, plant units.
    pub u_min: Option<f64>,
    /// Upper clamp on the applied command, plant units.
    pub u_max: Option<f64>,
    /// Transport delay between the controller and the plant, samples.
    pub delay_samples: usize,
    /// The set-point step through the daemon's acceleration- and jerk-limited shaper
    /// ([`super::setpoint`]) instead of as a step; None: a step (the thesis's scenario).
    pub setpoint_shaping: Option<SetpointConfig>,
}

impl Default for Scenario {
    /// The thesis's scenario: unit set-point step, unit input disturbance at 45 s, 90 s.
    fn default() -> Self {
        Scenario {
            duration_s: 90.0,
            setpoint: 1.0,
            disturbance: DisturbanceKind::Input,
            disturbance_time_s: 45.0,
            disturbance_size: 1.0,
            disturbance_end_s: None,
            u_min: None,
            u_max: None,
            delay_samples: 0,
            setpoint_shaping: None,
        }
    }
}

/// The sampled run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimOutput {
    /// Time, s.
    pub t: Vec<f64>,
    /// Set point, m/s.
    pub r: Vec<f64>,
    /// Measured speed (with any output disturbance), m/s.
    pub y: Vec<f64>,
    /// Applied command before any input disturbance is added, plant units.
    pub u: Vec<f64>,
    /// Disturbance.
    pub d: Vec<f64>,
}

/// Figures of merit of a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimFigures {
    /// Integral of |r - y| over the run, m.
    pub iae: f64,
    /// Integral of (r - y)^2 over the run, m^2/s.
    pub ise: f64,
    /// Overshoot of the set-point step (before the disturbance), percent of the step.
    pub overshoot_pct: f64,
    /// Last time before the disturbance that |y - r| exceeds 2 % of the step, s.
    pub settling_time_s: Option<f64>,
    /// Largest |y - r| after the disturbance, m/s.
    pub disturbance_peak_mps: f64,
    /// Time from the disturbance until |y - r| stays within the 2 % band; None: not within the run.
    pub recovery_time_s: Option<f64>,
    /// Integral of |r - y| after the disturbance, m.
    pub iae_after_disturbance: f64,
    /// Largest |u|, plant units.
    pub u_peak: f64,
    /// When the run blew up (non-finite or |y| > 1e6 m/s), s: the loop is unstable and the
    /// other figures are meaningless.
    pub diverged_at_s: Option<f64>,
}

const DIVERGED: f64 = 1e6;

/// The most samples one run may have (duration x rate + 1) when streamed
/// ([`simulate_each`]): past it a run takes hours and its CSV tens of gigabytes.
pub const MAX_SAMPLES: u64 = 100_000_000;

/// The most samples [`simulate`] keeps in memory (5 x 8 bytes each: 400 MB).
pub const MAX_STORED_SAMPLES: u64 = 10_000_000;

/// The longest transport delay a run may have, samples (the delay line is kept in memory).
pub const MAX_DELAY_SAMPLES: usize = 1_000_000;

/// One sample of a run, as [`SimOutput`] stores it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t: f64,
    /// Set point, m/s.
    pub r: f64,
    /// Measured speed (with any output disturbance), m/s.
    pub y: f64,
    /// Applied command before any input disturbance is added, plant units.
    pub u: f64,
    /// Disturbance.
    pub d: f64,
}

/// The number of samples `scenario` has at `design`'s rate, refused past `limit`.
fn sample_count(design: &Design, scenario: &Scenario, limit: u64) -> Result<usize, DesignError> {
    let n = (scenario.duration_s / design.period_s()).round() + 1.0;
    if !(n.is_finite() && n <= limit as f64) {
        return Err(DesignError::Parameter(format!(
            "{} s at {} Hz is {n:.3e} samples, above the limit of {limit} per run: shorten the duration or lower the rate",
            short(scenario.duration_s),
            short(design.spec.rate_hz)
        )));
    }
    if scenario.delay_samples > MAX_DELAY_SAMPLES {
        return Err(DesignError::Parameter(format!(
            "a delay of {} samples is above the limit of {MAX_DELAY_SAMPLES}",
            scenario.delay_samples
        )));
    }
    Ok(n as usize)
}

/// `x` as written, or in scientific notation when that would be a long line of digits.
fn short(x: f64) -> String {
    if x.abs() < 1e9 {
        x.to_string()
    } else {
        format!("{x:e}")
    }
}

/// Runs `scenario` on `design` with the design's plant in the loop, keeping every sample
/// (at most [`MAX_STORED_SAMPLES`]; [`simulate_each`] streams longer runs).
pub fn simulate(
    design: &Design,
    scenario: &Scenario,
) -> Result<(SimOutput, SimFigures), DesignError> {
    validate_scenario(scenario)?;
    let n = sample_count(design, scenario, MAX_STORED_SAMPLES)?;
    let mut out = SimOutput {
        t: Vec::with_capacity(n),
        r: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        u: Vec::with_capacity(n),
        d: Vec::with_capacity(n),
    };
    let figs = simulate_each(design, scenario, |s: &Sample| -> Result<(), DesignError> {
        out.t.push(s.t);
        out.r.push(s.r);
        out.y.push(s.y);
        out.u.push(s.u);
        out.d.push(s.d);
        Ok(())
    })?;
    Ok((out, figs))
}

fn validate_scenario(scenario: &Scenario) -> Result<(), DesignError> {
    if !(scenario.duration_s.is_finite() && scenario.duration_s > 0.0) {
        return Err(DesignError::Parameter(
            "duration must be a positive number of seconds".into(),
        ));
    }
    if let (Some(lo), Some(hi)) = (scenario.u_min, scenario.u_max) {
        if lo > hi {
            return Err(DesignError::Parameter(format!(
                "u_min {lo} is above u_max {hi}"
            )));
        }
    }
    Ok(())
}

/// The plant side of the closed loop, one controller period at a time: the loop of
/// [`simulate_loop`] is the same whatever is in it (the design's LTI plant by ZOH here, the
/// nonlinear vehicle of `plant/` in `offline::realistic`).
pub trait LoopPlant {
    /// The speed deviation the controller measures at the start of the period beginning at
    /// `t_s` (before the scenario's output disturbance), m/s. Must not depend on the command
    /// of this period (the plant is strictly proper).
    fn output(&mut self, t_s: f64) -> f64;
    /// Applies effort `u` (plant units, the scenario's input disturbance included) for the
    /// period beginning at `t_s`.
    fn advance(&mut self, t_s: f64, u: f64);
}

/// The design's plant discretised by exact ZOH at the loop period.
struct ZohPlant(crate::lti::DiscreteSsState);

impl LoopPlant for ZohPlant {
    fn output(&mut self, _t_s: f64) -> f64 {
        self.0.free_output()
    }
    fn advance(&mut self, _t_s: f64, u: f64) {
        self.0.commit(u);
    }
}

/// Runs `scenario` on `design` in constant memory: hands each sample to `on_sample` as it is
/// made and computes the figures online (the same figures, to the bit, as [`figures`] of the
/// stored run). At most [`MAX_SAMPLES`] samples; a run that diverges stops at that sample.
pub fn simulate_each<E: From<DesignError>>(
    design: &Design,
    scenario: &Scenario,
    on_sample: impl FnMut(&Sample) -> Result<(), E>,
) -> Result<SimFigures, E> {
    let ts = design.period_s();
    let plant = c2d_zoh(&Ss::from_tf(&design.plant).map_err(DesignError::from)?, ts)
        .and_then(|p| p.state())
        .map_err(DesignError::from)?;
    if plant.feedthrough() != 0.0 {
        return Err(
            DesignError::Parameter("the plant in the loop must be strictly proper".into()).into(),
        );
    }
    let setpoint = scenario.setpoint;
    simulate_loop(
        design,
        scenario,
        &mut ZohPlant(plant),
        |_| setpoint,
        FigureAccumulator::new(scenario, ts),
        on_sample,
    )
}

/// The closed loop of [`simulate_each`] with any plant: the set speed (deviation, m/s) at
/// each sample's time from `setpoint_at` (through the scenario's shaper, if any), the
/// scenario's disturbance, clamp and delay, the daemon's controller with its anti-windup, and
/// the figures accumulated by `figs`.
pub fn simulate_loop<E: From<DesignError>, P: LoopPlant>(
    design: &Design,
    scenario: &Scenario,
    plant: &mut P,
    setpoint_at: impl Fn(f64) -> f64,
    mut figs: FigureAccumulator,
    mut on_sample: impl FnMut(&Sample) -> Result<(), E>,
) -> Result<SimFigures, E> {
    validate_scenario(scenario)?;
    let n = sample_count(design, scenario, MAX_SAMPLES)?;
    let ts = design.period_s();
    let mut ctrl = Controller::new(design)?;
    let mut delay = std::collections::VecDeque::from(vec![0.0; scenario.delay_samples]);
    // As in the daemon, the shaper is stepped before each computation: sample k sees the
    // profile at (k + 1) periods.
    let mut shaper = match scenario.setpoint_shaping {
        Some(cfg) => {
            cfg.validate()?;
            Some(Shaper::new(cfg, ts, 0.0))
        }
        None => None,
    };
    let mut diverged = false;
    for k in 0..n {
        let t = k as f64 * ts;
        let d = if scenario.disturbance != DisturbanceKind::None
            && t >= scenario.disturbance_time_s
            && scenario.disturbance_end_s.is_none_or(|end| t < end)
        {
            scenario.disturbance_size
        } else {
            0.0
        };
        let (d_in, d_out) = match scenario.disturbance {
            DisturbanceKind::Input => (d, 0.0),
            DisturbanceKind::Output => (0.0, d),
            DisturbanceKind::None => (0.0, 0.0),
        };
        let target = setpoint_at(t);
        let r = match &mut shaper {
            Some(s) => s.step(target),
            None => target,
        };
        let y = plant.output(t) + d_out;
        let u_cmd = ctrl.compute(r, y);
        let u = u_cmd.clamp(
            scenario.u_min.unwrap_or(f64::NEG_INFINITY),
            scenario.u_max.unwrap_or(f64::INFINITY),
        );
        ctrl.commit(u);
        delay.push_back(u);
        let u_plant = delay.pop_front().unwrap_or(u);
        plant.advance(t, u_plant + d_in);
        let sample = Sample { t, r, y, u, d };
        figs.push(&sample);
        on_sample(&sample)?;
        if !(y.is_finite() && y.abs() < DIVERGED) {
            diverged = true;
            break;
        }
    }
    Ok(figs.finish(diverged))
}

/// The figures of merit computed online, one sample at a time, in constant memory.
#[derive(Clone, Debug)]
pub struct FigureAccumulator {
    step: f64,
    band: f64,
    ts: f64,
    td: f64,
    iae: f64,
    ise: f64,
    iae_d: f64,
    peak_y: f64,
    dpeak: f64,
    upeak: f64,
    last_out_before: Option<f64>,
    last_out_after: Option<f64>,
    end: Option<f64>,
}

impl FigureAccumulator {
    /// For a run of `sc` (set-point step at t = 0, disturbance as in `sc`) sampled every `ts`.
    pub fn new(sc: &Scenario, ts: f64) -> FigureAccumulator {
        let step = sc.setpoint;
        let band = 0.02
            * if step != 0.0 {
                step.abs()
            } else {
                sc.disturbance_size.abs().max(1e-9)
            };
        FigureAccumulator {
            step,
            band,
            ts,
            td: if sc.disturbance == DisturbanceKind::None {
                f64::INFINITY
            } else {
                sc.disturbance_time_s
            },
            iae: 0.0,
            ise: 0.0,
            iae_d: 0.0,
            peak_y: f64::NEG_INFINITY,
            dpeak: 0.0,
            upeak: 0.0,
            last_out_before: None,
            last_out_after: None,
            end: None,
        }
    }

    /// Takes the next sample.
    pub fn push(&mut self, s: &Sample) {
        self.end = Some(s.t);
        let (t, e) = (s.t, s.r - s.y);
        // A recorded run has no set point while disengaged: nothing to measure there.
        if s.r.is_nan() || s.y.is_nan() {
            return;
        }
        let ts = self.ts;
        self.iae += e.abs() * ts;
        self.ise += e * e * ts;
        self.upeak = self.upeak.max(s.u.abs());
        if t < self.td {
            self.peak_y = self.peak_y.max(s.y * self.step.signum());
            if e.abs() > self.band {
                self.last_out_before = Some(t);
            }
        } else {
            self.iae_d += e.abs() * ts;
            self.dpeak = self.dpeak.max(e.abs());
            if e.abs() > self.band {
                self.last_out_after = Some(t);
            }
        }
    }

    /// The figures of the samples taken; `diverged`: the run was stopped as unstable.
    pub fn finish(&self, diverged: bool) -> SimFigures {
        let (ts, td, step) = (self.ts, self.td, self.step);
        let end = self.end.unwrap_or(0.0);
        let recovery = if td.is_finite() {
            match self.last_out_after {
                None => Some(0.0),
                Some(t) if end - t > 5.0 * ts => Some(t + ts - td),
                Some(_) => None,
            }
        } else {
            None
        };
        let settling = match self.last_out_before {
            None => Some(0.0),
            Some(t) if t + ts < td.min(end) => Some(t + ts),
            Some(_) => None,
        };
        SimFigures {
            iae: self.iae,
            ise: self.ise,
            overshoot_pct: if step != 0.0 {
                ((self.peak_y - step.abs()) / step.abs() * 100.0).max(0.0)
            } else {
                0.0
            },
            settling_time_s: settling,
            disturbance_peak_mps: self.dpeak,
            recovery_time_s: recovery,
            iae_after_disturbance: self.iae_d,
            u_peak: self.upeak,
            diverged_at_s: if diverged || !self.iae.is_finite() {
                Some(end)
            } else {
                None
            },
        }
    }
}

/// Figures of merit of a sampled run `o` (uniform sample time `ts`, set-point step at t = 0
/// of size `sc.setpoint`, disturbance as in `sc`): also used on runs recorded from a bus.
pub fn figures(o: &SimOutput, sc: &Scenario, ts: f64, diverged: bool) -> SimFigures {
    let mut acc = FigureAccumulator::new(sc, ts);
    for k in 0..o.t.len() {
        acc.push(&Sample {
            t: o.t[k],
            r: o.r[k],
            y: o.y[k],
            u: o.u[k],
            d: o.d[k],
        });
    }
    acc.finish(diverged)
}
