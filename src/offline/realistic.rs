//! `imcctl sim --plant realistic`: the offline closed loop of [`crate::imc::simulate`] (the
//! daemon's controller, structure, anti-windup, set-point shaper, clamp and delay) with
//! `plant/`'s realistic vehicle in the loop instead of the design's LTI plant: drag, rolling
//! resistance, grade, four wheels with tyre slip on a Burckhardt friction curve.
//!
//! The loop is engaged from t = 0 at the operating point's speed, with `u = 0` holding it
//! (the emulator's convention: the powertrain's trim force is the resistance there; the
//! daemon's deviation form around the engagement point). The command is clamped to the
//! daemon's envelope limits through its effort scale (`--u-min/--u-max` override them); the
//! envelope's rate limits and traction control are not modelled here, so a run whose driven
//! wheels slip past the daemon's traction-control threshold stops being what the vehicle
//! would do and is reported as WHEELSPIN.
//!
//! The vehicle comes from an `imcd-plant` scenario file (its `[plant]` G(s) and
//! `[plant.realistic]`, `v0_mps`, `[actuator]`, its surface patches and `[[disturbance]]`
//! items on their own time axis, its `set-speed` presses as set-point changes); the powertrain
//! is shaped at the scenario's `v0_mps` with its mass ([`RealisticPlant::at_point`]), and
//! an [`OperatingPoint`] may start the run elsewhere (speed, steady grade, mass, base surface).

use serde::Serialize;

use crate::imc::simulate::{
    simulate_loop, DisturbanceKind, FigureAccumulator, LoopPlant, Sample, Scenario as LoopScenario,
    SimFigures,
};
use crate::imc::{Design, DesignError};
use crate::lti::Tf;
use crate::plant::realistic::{OperatingPoint, RealisticPlant, Road, VehicleParams};
use crate::plant::scenario::{secs_to_ns, ActuatorMap, Disturbance, DriverEvent, Scenario};
use crate::plant::schedule::Schedule;
use crate::plant::tyre::Surface;
use crate::plant::PlantError;
use crate::safety::EnvelopeConfig;

/// Why a realistic run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum RealisticError {
    /// The vehicle or the point is not valid (names the parameter).
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The loop could not run (design, scenario, sample count).
    #[error(transparent)]
    Design(#[from] DesignError),
    /// The controller period is not a whole number of the plant's internal steps.
    #[error("the loop period {period_s} s is not a whole number of the plant's internal steps of {step_s} s")]
    Period {
        /// Controller period, s.
        period_s: f64,
        /// Plant internal step, s.
        step_s: f64,
    },
}

/// The vehicle and its road over time: what a scenario file gives.
#[derive(Clone, Debug)]
pub struct Vehicle {
    /// The speed response the powertrain is shaped to reproduce (eq 4.9 by default).
    pub g: Tf,
    /// The vehicle as shaped (its mass is the nominal mass).
    pub params: VehicleParams,
    /// Where the powertrain was shaped, m/s (the scenario's `v0_mps`).
    pub shaped_at_mps: f64,
    /// The plant's internal step, ns.
    pub internal_step_ns: u64,
    /// The daemon's effort scale, as the scenario's `[actuator]` (kept equal to imcd's).
    pub actuator: ActuatorMap,
    /// The scenario itself (disturbances, surface patches, set-speed presses).
    pub scenario: Scenario,
}

impl Vehicle {
    /// The vehicle of a scenario file. A linear-mode scenario gets the default vehicle
    /// (`[plant.realistic]` is only allowed in realistic mode).
    pub fn from_scenario(s: &Scenario) -> Result<Vehicle, RealisticError> {
        let g = Tf::from_descending(&s.plant.num, &s.plant.den).map_err(PlantError::from)?;
        let params = s.plant.realistic.clone().unwrap_or_default();
        params.validate()?;
        Ok(Vehicle {
            g,
            params,
            shaped_at_mps: s.v0_mps,
            internal_step_ns: s.internal_step_ns(),
            actuator: s.actuator,
            scenario: s.clone(),
        })
    }

    /// The set-point changes of the scenario's presses, as (time s, set speed relative to the
    /// engaged speed `v_mps`): `set-speed` presses and engages naming a set speed; engage,
    /// cancel and the brake pedal themselves are the emulator's (the offline loop runs
    /// engaged from t = 0).
    pub fn setpoint_changes(&self, v_mps: f64) -> Vec<(f64, f64)> {
        let mut set = v_mps;
        let mut out = Vec::new();
        let mut events: Vec<&DriverEvent> = self.scenario.driver.iter().collect();
        events.sort_by(|a, b| a.at_s().total_cmp(&b.at_s()));
        for e in events {
            match *e {
                DriverEvent::SetSpeed {
                    at_s,
                    set_speed_mps,
                    delta_mps,
                } => {
                    set = set_speed_mps.unwrap_or(set) + delta_mps.unwrap_or(0.0);
                    out.push((at_s, set - v_mps));
                }
                DriverEvent::Engage {
                    at_s,
                    set_speed_mps: Some(s),
                    ..
                } => {
                    set = s;
                    out.push((at_s, set - v_mps));
                }
                _ => {}
            }
        }
        out
    }

    /// When the scenario's first disturbance starts, s (None: it has none).
    pub fn first_disturbance_s(&self) -> Option<f64> {
        self.scenario
            .disturbances
            .iter()
            .map(|d| match *d {
                Disturbance::InputStep { start_s, .. }
                | Disturbance::OutputStep { start_s, .. }
                | Disturbance::InputSine { start_s, .. }
                | Disturbance::GradeStep { start_s, .. }
                | Disturbance::GradeSine { start_s, .. } => start_s,
            })
            .min_by(f64::total_cmp)
    }

    /// The daemon's default envelope limits as efforts: (`-brake_max_pct`,
    /// `throttle_max_pct`) through the effort scale.
    pub fn envelope_limits(&self) -> (f64, f64) {
        let env = EnvelopeConfig::default();
        (
            -env.brake_max_pct / self.actuator.brake_pct_per_unit,
            env.throttle_max_pct / self.actuator.throttle_pct_per_unit,
        )
    }
}

/// Where a run starts, relative to the vehicle as shaped.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Point {
    /// Engaged speed, m/s.
    pub speed_mps: f64,
    /// Steady grade, percent (the scenario's grade disturbances add to it).
    pub grade_pct: f64,
    /// Mass change from the shaped vehicle's, percent.
    pub mass_pct: f64,
    /// The road outside the scenario's patches (None: the vehicle's `surface`).
    pub surface: Option<Surface>,
}

impl Point {
    /// The vehicle's own point: its shaping speed, flat, its mass, its surface.
    pub fn nominal(v: &Vehicle) -> Point {
        Point {
            speed_mps: v.shaped_at_mps,
            grade_pct: 0.0,
            mass_pct: 0.0,
            surface: None,
        }
    }

    /// "v 20 m/s grade +6 % mass -20 % dry-asphalt".
    pub fn name(&self) -> String {
        format!(
            "v {} m/s grade {:+} % mass {:+} % {}",
            self.speed_mps,
            self.grade_pct,
            self.mass_pct,
            self.surface
                .map_or("(vehicle's surface)".to_string(), surface_word)
        )
    }
}

/// The scenario file's word for a surface.
pub fn surface_word(s: Surface) -> String {
    match s {
        Surface::DryAsphalt => "dry-asphalt",
        Surface::WetAsphalt => "wet-asphalt",
        Surface::DryConcrete => "dry-concrete",
        Surface::Snow => "snow",
        Surface::Ice => "ice",
    }
    .to_string()
}

/// What the vehicle did over a run, besides the loop's figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct VehicleFigures {
    /// Largest driven-wheel slip (mean of the driven axle; positive = wheelspin).
    pub slip_peak: f64,
    /// Most negative slip of any wheel (braking).
    pub slip_min: f64,
    /// Largest share of the friction the road offers that the tyres used: sum |F_i| over
    /// sum mu_max N_i.
    pub friction_use_peak: f64,
    /// Lowest vehicle speed, m/s.
    pub speed_min_mps: f64,
    /// Vehicle speed at the end, m/s.
    pub speed_end_mps: f64,
    /// Net wheel force demand at the end, N.
    pub force_demand_end_n: f64,
    /// Sum of the tyre forces at the end, N.
    pub tyre_force_end_n: f64,
}

/// The vehicle at the end of one loop period (handed to [`run`]'s callback with the loop's
/// sample of the period's start).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct VehicleSample {
    /// Vehicle speed, m/s.
    pub speed_mps: f64,
    /// Driven-wheel slip (mean of the driven axle).
    pub slip: f64,
    /// Sum of the four tyre forces, N.
    pub tyre_force_n: f64,
    /// Net wheel force demand of the powertrain and brakes, N.
    pub force_demand_n: f64,
    /// Road grade, percent.
    pub grade_pct: f64,
    /// Peak friction coefficient of the road.
    pub mu_max: f64,
}

/// The realistic plant as the loop sees it, stepping the internal steps of one period.
struct LoopVehicle<'a> {
    now: &'a std::cell::Cell<VehicleSample>,
    plant: RealisticPlant,
    schedule: Schedule,
    v0_mps: f64,
    grade_pct: f64,
    step_ns: u64,
    steps: u64,
    k: u64,
    figs: VehicleFigures,
}

impl LoopPlant for LoopVehicle<'_> {
    fn output(&mut self, _t_s: f64) -> f64 {
        let t_ns = self.k * self.step_ns;
        self.plant.speed_mps() - self.v0_mps + self.schedule.output_mps(t_ns)
    }

    fn advance(&mut self, _t_s: f64, u: f64) {
        for _ in 0..self.steps {
            let t_ns = self.k * self.step_ns;
            let grade_pct = self.grade_pct + self.schedule.grade_pct(t_ns);
            let road = Road {
                grade_rad: (grade_pct / 100.0).atan(),
                tyre: self.schedule.tyre(t_ns),
            };
            self.plant.step(u + self.schedule.input(t_ns), &road);
            self.k += 1;
            let f = &mut self.figs;
            f.slip_peak = f.slip_peak.max(self.plant.driven_slip());
            for s in self.plant.wheel_slips() {
                f.slip_min = f.slip_min.min(s);
            }
            let v = self.plant.speed_mps();
            f.speed_min_mps = f.speed_min_mps.min(v);
            let mu_max = road.tyre.peak().1;
            let grip = mu_max
                * self.plant.params().mass_kg
                * crate::plant::realistic::G_MPS2
                * road.grade_rad.cos();
            let used: f64 = self.plant.tyre_forces_n().iter().map(|x| x.abs()).sum();
            if grip > 0.0 {
                f.friction_use_peak = f.friction_use_peak.max(used / grip);
            }
            self.now.set(VehicleSample {
                speed_mps: v,
                slip: self.plant.driven_slip(),
                tyre_force_n: self.plant.tyre_forces_n().iter().sum(),
                force_demand_n: self.plant.force_demand_n(),
                grade_pct,
                mu_max,
            });
        }
    }
}

/// The verdict on a run.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "verdict", rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Verdict {
    /// Stable, within the traction-control threshold, and back within 2 % after the load
    /// (or settled on the set point when there is none).
    Ok,
    /// The loop blew up.
    Diverged {
        /// When, s.
        at_s: f64,
    },
    /// The driven wheels slipped past the daemon's traction-control threshold.
    Wheelspin {
        /// Peak driven slip.
        slip: f64,
        /// The threshold (`safety.slip_threshold`).
        threshold: f64,
    },
    /// The vehicle came to a standstill.
    Stopped,
    /// Not back within 2 % of the step by the end of the run.
    NotSettled,
}

impl Verdict {
    /// The word for the verdict, as printed.
    pub fn word(&self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Diverged { .. } => "DIVERGED",
            Verdict::Wheelspin { .. } => "WHEELSPIN",
            Verdict::Stopped => "STOPPED",
            Verdict::NotSettled => "NOT SETTLED",
        }
    }

    /// A limit was hit or the loop diverged (`imcctl sim` exits 2); not settling is not one.
    pub fn is_failure(&self) -> bool {
        !matches!(self, Verdict::Ok | Verdict::NotSettled)
    }
}

/// A realistic run's results.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RealisticRun {
    /// The point.
    pub point: Point,
    /// The loop's figures (as `imcctl sim`'s, against the set point and the first load).
    pub figures: SimFigures,
    /// The vehicle's figures.
    pub vehicle: VehicleFigures,
    /// The verdict.
    pub verdict: Verdict,
}

/// Runs the loop `sc` of `design` on `vehicle` started at `point`. The set point is
/// `sc.setpoint` from t = 0 plus the scenario's set-speed changes; the loop's own
/// disturbance is `sc`'s, and the scenario's items act in the vehicle. The figures'
/// recovery counts from `sc`'s disturbance, or the scenario's first when `sc` has none.
pub fn run(
    design: &Design,
    sc: &LoopScenario,
    vehicle: &Vehicle,
    point: &Point,
    mut on_sample: impl FnMut(&Sample, &VehicleSample) -> anyhow::Result<()>,
) -> anyhow::Result<RealisticRun> {
    let step_ns = vehicle.internal_step_ns;
    let period_ns = secs_to_ns(design.period_s());
    if step_ns == 0 || !period_ns.is_multiple_of(step_ns) || period_ns == 0 {
        return Err(RealisticError::Period {
            period_s: design.period_s(),
            step_s: step_ns as f64 * 1e-9,
        }
        .into());
    }
    let mut params = vehicle.params.clone();
    if let Some(s) = point.surface {
        params.surface = s;
        params.burckhardt = None;
    }
    let tyre = params.tyre();
    let op = OperatingPoint {
        speed_mps: point.speed_mps,
        grade_rad: (point.grade_pct / 100.0).atan(),
        mass_kg: params.mass_kg * (1.0 + point.mass_pct / 100.0),
        trim_force_n: None,
    };
    let plant = RealisticPlant::at_point(
        &vehicle.g,
        vehicle.shaped_at_mps,
        &params,
        &op,
        step_ns as f64 * 1e-9,
        tyre,
    )
    .map_err(RealisticError::from)?;
    let now = std::cell::Cell::new(VehicleSample::default());
    let mut lv = LoopVehicle {
        now: &now,
        plant,
        schedule: Schedule::new(&vehicle.scenario, tyre),
        v0_mps: point.speed_mps,
        grade_pct: point.grade_pct,
        step_ns,
        steps: period_ns / step_ns,
        k: 0,
        figs: VehicleFigures {
            speed_min_mps: point.speed_mps,
            ..VehicleFigures::default()
        },
    };
    let changes = vehicle.setpoint_changes(point.speed_mps);
    let base = sc.setpoint;
    let setpoint_at = |t: f64| {
        changes
            .iter()
            .rev()
            .find(|(at, _)| *at <= t)
            .map_or(base, |c| c.1)
    };
    // The figures' step is the largest set-point change, their load the first one.
    let mut fig_sc = sc.clone();
    let largest = changes
        .iter()
        .map(|c| c.1)
        .fold(base, |a, b| if b.abs() > a.abs() { b } else { a });
    fig_sc.setpoint = largest;
    if sc.disturbance == DisturbanceKind::None {
        if let Some(t) = vehicle.first_disturbance_s() {
            fig_sc.disturbance = DisturbanceKind::Input;
            fig_sc.disturbance_time_s = t;
            fig_sc.disturbance_size = 1.0;
        }
    }
    let figs = FigureAccumulator::new(&fig_sc, design.period_s());
    let figures = simulate_loop(design, sc, &mut lv, setpoint_at, figs, |s: &Sample| {
        on_sample(s, &now.get())
    })?;
    let mut vf = lv.figs;
    vf.speed_end_mps = lv.plant.speed_mps();
    vf.force_demand_end_n = lv.plant.force_demand_n();
    vf.tyre_force_end_n = lv.plant.tyre_forces_n().iter().sum();
    let threshold = EnvelopeConfig::default().slip_threshold;
    let settled = if fig_sc.disturbance == DisturbanceKind::None {
        figures.settling_time_s.is_some()
    } else {
        figures.recovery_time_s.is_some()
    };
    let verdict = if let Some(at_s) = figures.diverged_at_s {
        Verdict::Diverged { at_s }
    } else if vf.slip_peak > threshold {
        Verdict::Wheelspin {
            slip: vf.slip_peak,
            threshold,
        }
    } else if vf.speed_min_mps <= 0.0 {
        Verdict::Stopped
    } else if !settled {
        Verdict::NotSettled
    } else {
        Verdict::Ok
    };
    Ok(RealisticRun {
        point: *point,
        figures,
        vehicle: vf,
        verdict,
    })
}

/// The scenario `imcctl sim --plant realistic` runs without `--scenario`: the default
/// vehicle (plant/'s realistic defaults: 1500 kg, front-wheel drive, dry asphalt, shaped for
/// eq 4.9 at 20 m/s), nothing scheduled (the loop's set point and load come from the flags).
pub fn default_vehicle() -> Result<Vehicle, RealisticError> {
    let s = Scenario::parse(
        "duration_s = 90.0\nv0_mps = 20.0\n[plant]\nmode = \"realistic\"\n",
        "the default realistic scenario",
    )
    .map_err(PlantError::from)?;
    Vehicle::from_scenario(&s)
}
