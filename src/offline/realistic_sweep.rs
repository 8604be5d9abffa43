//! `imcctl robust --realistic`: the design run on plant/'s realistic vehicle at a grid of
//! operating points (speed, steady grade, mass, road), each with the same loop scenario, and
//! the worst of each figure.
//!
//! Every point runs [`super::realistic::run`]: engaged at the point's speed with `u = 0`
//! holding it, a +1 m/s set-point step at t = 0 and a unit input load at 45 s, 90 s (the
//! thesis scenario, as `imcctl robust` runs it on the LTI set), the daemon's one sample of transport delay and its envelope clamp. A point the road cannot
//! carry (the cruise force there is above what the tyres can transmit) is INFEASIBLE: no
//! controller can hold it, so it is listed and left out of the verdict.

use serde::Serialize;

use super::realistic::{self, surface_word, Point, RealisticError, RealisticRun, Vehicle};
use crate::imc::simulate::{DisturbanceKind, Scenario as LoopScenario};
use crate::imc::Design;
use crate::plant::tyre::Surface;

/// The operating points: every combination of the four axes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Grid {
    /// Engaged speeds, m/s.
    pub speeds_mps: Vec<f64>,
    /// Steady grades, percent.
    pub grades_pct: Vec<f64>,
    /// Mass changes, percent.
    pub masses_pct: Vec<f64>,
    /// Roads.
    pub surfaces: Vec<Surface>,
}

impl Default for Grid {
    /// Speed 5, 10, 20, 30, 40 m/s; grade -6, 0, +6 %; mass -20, 0, +20 %; dry asphalt, wet
    /// asphalt, ice: 135 points.
    fn default() -> Self {
        Grid {
            speeds_mps: vec![5.0, 10.0, 20.0, 30.0, 40.0],
            grades_pct: vec![-6.0, 0.0, 6.0],
            masses_pct: vec![-20.0, 0.0, 20.0],
            surfaces: vec![Surface::DryAsphalt, Surface::WetAsphalt, Surface::Ice],
        }
    }
}

impl Grid {
    /// The points, road outermost, then speed, grade, mass.
    pub fn points(&self) -> Vec<Point> {
        let mut out = Vec::new();
        for &surface in &self.surfaces {
            for &speed_mps in &self.speeds_mps {
                for &grade_pct in &self.grades_pct {
                    for &mass_pct in &self.masses_pct {
                        out.push(Point {
                            speed_mps,
                            grade_pct,
                            mass_pct,
                            surface: Some(surface),
                        });
                    }
                }
            }
        }
        out
    }

    /// One line naming the grid.
    pub fn describe(&self) -> String {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "speed {{{}}} m/s x grade {{{}}} % x mass {{{}}} % x road {{{}}}: {} points",
            list(&self.speeds_mps),
            list(&self.grades_pct),
            list(&self.masses_pct),
            self.surfaces
                .iter()
                .map(|s| surface_word(*s))
                .collect::<Vec<_>>()
                .join(", "),
            self.speeds_mps.len()
                * self.grades_pct.len()
                * self.masses_pct.len()
                * self.surfaces.len()
        )
    }
}

/// The loop scenario every point runs (see the module doc), with `vehicle`'s envelope clamp.
pub fn point_scenario(vehicle: &Vehicle) -> LoopScenario {
    let (u_min, u_max) = vehicle.envelope_limits();
    LoopScenario {
        duration_s: 90.0,
        setpoint: 1.0,
        disturbance: DisturbanceKind::Input,
        disturbance_time_s: 45.0,
        disturbance_size: 1.0,
        disturbance_end_s: None,
        u_min: Some(u_min),
        u_max: Some(u_max),
        delay_samples: 1,
        setpoint_shaping: None,
    }
}

/// One point's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "kebab-case")]
pub enum PointOutcome {
    /// The run.
    Ran(RealisticRun),
    /// The road cannot carry the force the point needs.
    Infeasible {
        /// The point.
        point: Point,
        /// Why.
        reason: String,
    },
}

/// The worst value of one figure over the points that ran, and where.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WorstAt {
    /// The value (`None`: not within the run, for the recovery).
    pub value: Option<f64>,
    /// The point.
    pub point: String,
}

/// The sweep's report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepReport {
    /// The grid.
    pub grid: Grid,
    /// What every point ran.
    pub scenario: LoopScenario,
    /// Each point, in [`Grid::points`] order.
    pub points: Vec<PointOutcome>,
    /// Largest IAE after the load, m.
    pub worst_iae_after_load: Option<WorstAt>,
    /// Slowest recovery (2 %) after the load, s.
    pub worst_recovery: Option<WorstAt>,
    /// Largest |u|, plant units.
    pub worst_u_peak: Option<WorstAt>,
    /// Largest driven-wheel slip.
    pub worst_slip_peak: Option<WorstAt>,
    /// No point that ran failed.
    pub all_ok: bool,
}

impl SweepReport {
    /// The runs that failed (any verdict but ok).
    pub fn failures(&self) -> Vec<&RealisticRun> {
        self.points
            .iter()
            .filter_map(|p| match p {
                PointOutcome::Ran(r) if r.verdict != realistic::Verdict::Ok => Some(r),
                _ => None,
            })
            .collect()
    }

    /// Points the road cannot carry.
    pub fn infeasible(&self) -> usize {
        self.points
            .iter()
            .filter(|p| matches!(p, PointOutcome::Infeasible { .. }))
            .count()
    }

    /// One line: "ok at all N points that ran" or "WORD at M of N: point, point, ...".
    pub fn verdict(&self) -> String {
        let ran = self.points.len() - self.infeasible();
        let f = self.failures();
        if f.is_empty() {
            return format!(
                "ok at all {ran} points that ran ({} infeasible)",
                self.infeasible()
            );
        }
        let mut words: Vec<&str> = f.iter().map(|r| r.verdict.word()).collect();
        words.sort_unstable();
        words.dedup();
        format!(
            "{} at {} of {ran} points: {}",
            words.join("/"),
            f.len(),
            f.iter()
                .map(|r| format!("{} ({})", r.point.name(), r.verdict.word()))
                .collect::<Vec<_>>()
                .join("; ")
        )
    }
}

/// Runs every point of `grid` on `vehicle` with `threads` worker threads (the result does
/// not depend on how many: each point is a run of its own, collected in grid order).
pub fn sweep(
    design: &Design,
    vehicle: &Vehicle,
    grid: &Grid,
    threads: usize,
) -> anyhow::Result<SweepReport> {
    let sc = point_scenario(vehicle);
    let points = grid.points();
    let threads = threads.clamp(1, points.len().max(1));
    let mut slots: Vec<Option<anyhow::Result<PointOutcome>>> =
        (0..points.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let (points, sc) = (&points, &sc);
                scope.spawn(move || {
                    (w..points.len())
                        .step_by(threads)
                        .map(|i| (i, one_point(design, sc, vehicle, &points[i])))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            let done = h.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
            for (i, r) in done {
                slots[i] = Some(r);
            }
        }
    });
    let outcomes = slots
        .into_iter()
        .map(|s| s.expect("every point is run by one worker"))
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(report(grid, sc, outcomes))
}

fn one_point(
    design: &Design,
    sc: &LoopScenario,
    vehicle: &Vehicle,
    point: &Point,
) -> anyhow::Result<PointOutcome> {
    match realistic::run(design, sc, vehicle, point, |_, _| Ok(())) {
        Ok(r) => Ok(PointOutcome::Ran(r)),
        Err(e) => match e.downcast::<RealisticError>() {
            Ok(RealisticError::Plant(p)) => Ok(PointOutcome::Infeasible {
                point: *point,
                reason: p.to_string(),
            }),
            Ok(other) => Err(other.into()),
            Err(e) => Err(e),
        },
    }
}

fn report(grid: &Grid, sc: LoopScenario, points: Vec<PointOutcome>) -> SweepReport {
    let runs: Vec<&RealisticRun> = points
        .iter()
        .filter_map(|p| match p {
            PointOutcome::Ran(r) => Some(r),
            PointOutcome::Infeasible { .. } => None,
        })
        .collect();
    // A diverged run's figures are meaningless: the worst figures are over the others.
    let finite: Vec<&RealisticRun> = runs
        .iter()
        .copied()
        .filter(|r| r.figures.diverged_at_s.is_none())
        .collect();
    let worst = |f: &dyn Fn(&RealisticRun) -> f64| {
        finite
            .iter()
            .max_by(|a, b| f(a).total_cmp(&f(b)))
            .map(|r| WorstAt {
                value: Some(f(r)),
                point: r.point.name(),
            })
    };
    let worst_recovery = finite
        .iter()
        .max_by(|a, b| {
            let key = |r: &RealisticRun| r.figures.recovery_time_s.unwrap_or(f64::INFINITY);
            key(a).total_cmp(&key(b))
        })
        .map(|r| WorstAt {
            value: r.figures.recovery_time_s,
            point: r.point.name(),
        });
    let all_ok = runs.iter().all(|r| r.verdict == realistic::Verdict::Ok);
    SweepReport {
        grid: grid.clone(),
        scenario: sc,
        worst_iae_after_load: worst(&|r| r.figures.iae_after_disturbance),
        worst_recovery,
        worst_u_peak: worst(&|r| r.figures.u_peak),
        worst_slip_peak: worst(&|r| r.vehicle.slip_peak),
        points,
        all_ok,
    }
}

impl std::fmt::Display for SweepReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "grid: {}", self.grid.describe())?;
        writeln!(
            f,
            "each point: engaged at its speed (u = 0 holds it), +{} m/s set point at t = 0, unit input load at {} s, {} s, {} sample of delay, command clamped to {:?}..{:?}",
            self.scenario.setpoint,
            self.scenario.disturbance_time_s,
            self.scenario.duration_s,
            self.scenario.delay_samples,
            self.scenario.u_min.unwrap_or(f64::NEG_INFINITY),
            self.scenario.u_max.unwrap_or(f64::INFINITY),
        )?;
        writeln!(
            f,
            "{:<14} {:>5} {:>6} {:>5}  {:<11} {:>9} {:>9} {:>7} {:>7} {:>6}",
            "road",
            "v",
            "grade",
            "mass",
            "verdict",
            "IAE_load",
            "recovery",
            "u_peak",
            "slip",
            "grip"
        )?;
        writeln!(
            f,
            "{:<14} {:>5} {:>6} {:>5}  {:<11} {:>9} {:>9} {:>7} {:>7} {:>6}",
            "", "m/s", "%", "%", "", "m", "s", "", "", "%"
        )?;
        for p in &self.points {
            match p {
                PointOutcome::Ran(r) => {
                    let q = &r.point;
                    writeln!(
                        f,
                        "{:<14} {:>5} {:>+6} {:>+5}  {:<11} {:>9.4} {:>9} {:>7.3} {:>7.4} {:>6.1}",
                        q.surface.map_or("-".into(), surface_word),
                        q.speed_mps,
                        q.grade_pct,
                        q.mass_pct,
                        r.verdict.word(),
                        r.figures.iae_after_disturbance,
                        r.figures
                            .recovery_time_s
                            .map_or("-".into(), |v| format!("{v:.2}")),
                        r.figures.u_peak,
                        r.vehicle.slip_peak,
                        r.vehicle.friction_use_peak * 100.0
                    )?;
                }
                PointOutcome::Infeasible { point: q, .. } => writeln!(
                    f,
                    "{:<14} {:>5} {:>+6} {:>+5}  {:<11} (the road cannot carry the cruise force)",
                    q.surface.map_or("-".into(), surface_word),
                    q.speed_mps,
                    q.grade_pct,
                    q.mass_pct,
                    "INFEASIBLE"
                )?,
            }
        }
        let show = |w: &Option<WorstAt>, unit: &str| match w {
            Some(WorstAt {
                value: Some(v),
                point,
            }) => format!("{v:.4}{unit} at {point}"),
            Some(WorstAt { value: None, point }) => format!("not within the run at {point}"),
            None => "-".into(),
        };
        writeln!(
            f,
            "worst IAE after the load: {}",
            show(&self.worst_iae_after_load, " m")
        )?;
        writeln!(
            f,
            "worst recovery (2 %): {}",
            show(&self.worst_recovery, " s")
        )?;
        writeln!(
            f,
            "worst peak command: {}",
            show(&self.worst_u_peak, " plant units")
        )?;
        writeln!(f, "worst driven slip: {}", show(&self.worst_slip_peak, ""))?;
        writeln!(
            f,
            "{} infeasible point(s) left out of the verdict (no controller can hold them)",
            self.infeasible()
        )?;
        writeln!(f, "verdict: {}", self.verdict())
    }
}
