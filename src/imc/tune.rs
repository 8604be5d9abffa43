//! The tuner: a search over lambda, lambda_d, the Q_D order and the cancel choice for the
//! designs that meet stated constraints, and the Pareto front of absolute noise gain against
//! the IAE after the load among them.
//!
//! The search is a grid and one refinement pass, both deterministic:
//!
//! - **Grid.** lambda and lambda_d each take `points` values log-spaced over `range_s`
//!   (each rounded to 3 significant digits, so a printed value is the value searched), the Q_D
//!   order each of `qd_orders` (an order below Q_D's numerator degree cannot be designed and is
//!   counted as such), the cancel choice `all` and `slowest`. A 1-DOF request searches lambda
//!   only.
//! - **Refinement.** For every point of the grid's front, its 8 neighbours at half the grid
//!   step in log lambda and log lambda_d (same Q_D order and cancel) are judged too; the front
//!   is then recomputed over everything judged.
//!
//! Each point is judged as `imcctl design` judges it ([`validate`] and the thesis scenario of
//! [`simulate_each`]): feasible when the design can be made, is stable as the daemon runs it,
//! its noise amplification max|Q Q_D|/|Q Q_D(0)| is at most the limit, its phase margin (the
//! smallest over the gain crossovers) is at least the minimum, its upper gain margin is at
//! least the minimum or there is none (no phase crossover with |L| < 1), and the run does not
//! diverge. With a robust set, a point must in addition be stable at every point of
//! [`robust::sweep`]; margins stay nominal. The sweep is the slow part, so it is run lazily:
//! only on points that are on the front of what is left (see [`robust_front`]), which gives
//! the same front as sweeping every feasible point.

use serde::Serialize;

use super::robust::{self, UncertaintySet};
use super::simulate::{simulate_each, Scenario};
use super::validate::validate;
use super::{Cancel, Design, DesignError, DesignSpec, Structure};

/// What a design must meet to be kept.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Constraints {
    /// Largest noise amplification max|Q Q_D(jw)| / |Q Q_D(0)| (the thesis's limit is 20).
    pub max_noise_amplification: f64,
    /// Largest absolute noise gain max|Q Q_D(jw)|, command units per m/s of speed noise (none:
    /// no limit). It bounds the command step one quantum of the measured speed causes, which
    /// the envelope's rate limits must not be made to clip (README "Recommended design").
    pub max_noise_gain: Option<f64>,
    /// Smallest phase margin, deg.
    pub min_phase_margin_deg: f64,
    /// Smallest upper gain margin, dB (no phase crossover counts as met).
    pub min_gain_margin_db: f64,
    /// When set, every point of this set must be stable too.
    pub robust: Option<UncertaintySet>,
}

impl Constraints {
    /// Checks the numbers; each error is one line naming the quantity.
    pub fn check(&self) -> Result<(), DesignError> {
        let bad = |m: String| Err(DesignError::Parameter(m));
        if !(self.max_noise_amplification.is_finite() && self.max_noise_amplification >= 1.0) {
            return bad(format!(
                "noise amplification limit {} must be a number of at least 1 (|Q Q_D| peaks at or above its DC gain)",
                self.max_noise_amplification
            ));
        }
        if let Some(g) = self.max_noise_gain {
            if !(g.is_finite() && g > 0.0) {
                return bad(format!(
                    "noise gain limit {g} must be a positive number (command units per m/s)"
                ));
            }
        }
        if !(self.min_phase_margin_deg.is_finite()
            && (0.0..180.0).contains(&self.min_phase_margin_deg))
        {
            return bad(format!(
                "minimum phase margin {} deg must be at least 0 and below 180 deg",
                self.min_phase_margin_deg
            ));
        }
        if !(self.min_gain_margin_db.is_finite() && self.min_gain_margin_db >= 0.0) {
            return bad(format!(
                "minimum gain margin {} dB must be a number of at least 0 dB",
                self.min_gain_margin_db
            ));
        }
        if let Some(set) = &self.robust {
            set.check()?;
        }
        Ok(())
    }
}

/// Which front point to name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// The lowest IAE after the load (ties: the lower noise gain).
    LoadIae,
    /// The fastest recovery to 2 % after the load (ties: the lower IAE).
    Recovery,
    /// The lowest IAE / IAE_min + noise gain / noise_min, both minima over the front.
    Weighted,
}

impl std::str::FromStr for Objective {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "load-iae" => Ok(Objective::LoadIae),
            "recovery" => Ok(Objective::Recovery),
            "weighted" => Ok(Objective::Weighted),
            _ => Err(format!(
                "unknown objective '{s}' (expected one of: load-iae recovery weighted)"
            )),
        }
    }
}

impl std::fmt::Display for Objective {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Objective::LoadIae => "load-iae",
            Objective::Recovery => "recovery",
            Objective::Weighted => "weighted",
        })
    }
}

/// The grid searched.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Grid {
    /// lambda and lambda_d from .0 to .1, s (log-spaced).
    pub range_s: (f64, f64),
    /// Values per lambda axis.
    pub points: usize,
    /// The Q_D orders tried.
    pub qd_orders: Vec<usize>,
    /// Judge the 8 half-step neighbours of every grid front point too.
    pub refine: bool,
    /// Set when the user fixed lambda (a design flag): the axis takes this value only.
    pub fixed_lambda_s: Option<f64>,
    /// Likewise lambda_d.
    pub fixed_lambda_d_s: Option<f64>,
    /// Likewise the Q_D order.
    pub fixed_qd_order: Option<usize>,
    /// Likewise the cancel choice.
    pub fixed_cancel: Option<Cancel>,
}

impl Default for Grid {
    /// 0.25..4 s with 9 values a axis (a step of sqrt 2), Q_D orders 1..=5, refined.
    fn default() -> Self {
        Grid {
            range_s: (0.25, 4.0),
            points: 9,
            qd_orders: (1..=5).collect(),
            refine: true,
            fixed_lambda_s: None,
            fixed_lambda_d_s: None,
            fixed_qd_order: None,
            fixed_cancel: None,
        }
    }
}

/// The most values a lambda axis may take.
pub const MAX_GRID_POINTS: usize = 100;

impl Grid {
    /// Checks the grid; each error is one line.
    pub fn check(&self) -> Result<(), DesignError> {
        let bad = |m: String| Err(DesignError::Parameter(m));
        let (lo, hi) = self.range_s;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) {
            return bad(format!(
                "lambda range {lo}..{hi} s must be positive numbers, low first"
            ));
        }
        if !(1..=MAX_GRID_POINTS).contains(&self.points) || (self.points == 1 && lo != hi) {
            return bad(format!(
                "grid points {} must be 2..={MAX_GRID_POINTS} (1 only when the range is one value)",
                self.points
            ));
        }
        if self.qd_orders.is_empty() || self.qd_orders.iter().any(|&n| n == 0 || n > 20) {
            return bad("Q_D orders must be 1..=20, at least one".into());
        }
        for v in [self.fixed_lambda_s, self.fixed_lambda_d_s]
            .into_iter()
            .flatten()
        {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("lambda {v} s must be a positive number"));
            }
        }
        Ok(())
    }

    /// The log-spaced values of a lambda axis, s.
    pub fn lambdas_s(&self) -> Vec<f64> {
        let (lo, hi) = self.range_s;
        if self.points == 1 {
            return vec![sig3(lo)];
        }
        let mut v: Vec<f64> = (0..self.points)
            .map(|k| sig3(lo * (hi / lo).powf(k as f64 / (self.points - 1) as f64)))
            .collect();
        v.dedup();
        v
    }

    /// The factor between neighbouring grid values.
    fn step(&self) -> f64 {
        let (lo, hi) = self.range_s;
        if self.points < 2 {
            1.0
        } else {
            (hi / lo).powf(1.0 / (self.points - 1) as f64)
        }
    }
}

/// `x` rounded to 3 significant digits (what the table prints, so a printed lambda is exact).
fn sig3(x: f64) -> f64 {
    let e = x.abs().log10().floor() as i32 - 2;
    let s = 10f64.powi(e.abs());
    if e >= 0 {
        (x / s).round() * s
    } else {
        (x * s).round() / s
    }
}

/// One point of the search: the tuning and how it did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Point {
    /// lambda, s.
    pub lambda_s: f64,
    /// lambda_d, s (the spec's value for 1-DOF, unused).
    pub lambda_d_s: f64,
    /// Q_D order n (None: 1-DOF).
    pub qd_order: Option<usize>,
    /// The cancel choice.
    pub cancel: Cancel,
    /// max|Q Q_D(jw)| / |Q Q_D(0)|.
    pub noise_amplification: f64,
    /// max|Q Q_D(jw)|: command per m/s of speed noise (the front's x).
    pub noise_gain_peak: f64,
    /// IAE after the unit load of the thesis scenario, m (the front's y).
    pub iae_after_load: f64,
    /// Recovery to 2 % after the load, s (None: not within the run).
    pub recovery_time_s: Option<f64>,
    /// Phase margin, deg (nominal).
    pub phase_margin_deg: Option<f64>,
    /// Upper gain margin, dB (None: no phase crossover with |L| < 1).
    pub gain_margin_db: Option<f64>,
    /// Largest |u| of the scenario.
    pub u_peak: f64,
    /// With `--robust`: the largest spectral radius over the set (None: not swept).
    pub robust_spectral_radius: Option<f64>,
    /// Found by the refinement pass rather than on the grid.
    pub refined: bool,
}

impl Point {
    /// The design flags that make this design (for `imcctl design|sim|robust`).
    pub fn flags(&self) -> String {
        match self.qd_order {
            None => format!("--structure 1dof --lambda {}", self.lambda_s),
            Some(n) => format!(
                "--structure 2dof --lambda {} --lambda-d {} --qd-order {n} --cancel {}",
                self.lambda_s, self.lambda_d_s, self.cancel
            ),
        }
    }

    fn key(&self) -> Key {
        (
            self.lambda_s.to_bits(),
            self.lambda_d_s.to_bits(),
            self.qd_order,
            self.cancel == Cancel::All,
        )
    }
}

type Key = (u64, u64, Option<usize>, bool);

/// Counts of what was judged.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Counts {
    /// Tunings judged (grid and refinement).
    pub judged: usize,
    /// Of those, found by the refinement.
    pub refined: usize,
    /// Could not be designed (e.g. a Q_D order below its numerator degree).
    pub not_designable: usize,
    /// Unstable (nominal) or diverged.
    pub unstable: usize,
    /// Stable but above the noise limit.
    pub too_noisy: usize,
    /// Below a margin.
    pub short_of_margin: usize,
    /// Met the nominal constraints.
    pub nominal_feasible: usize,
    /// Robust sweeps run.
    pub robust_swept: usize,
    /// Swept and unstable somewhere in the set.
    pub robust_unstable: usize,
}

/// The tuner's result.
#[derive(Clone, Debug, Serialize)]
pub struct TuneReport {
    /// The request the tunings vary (plant, model, structure, rate...).
    pub base: DesignSpec,
    /// The constraints.
    pub constraints: Constraints,
    /// The grid.
    pub grid: Grid,
    /// The lambda values of the grid, s.
    pub grid_lambdas_s: Vec<f64>,
    /// The objective.
    pub objective: Objective,
    /// The formula of the objective, in words.
    pub objective_rule: String,
    /// Counts.
    pub counts: Counts,
    /// The Pareto front, by increasing noise gain (so by decreasing IAE).
    pub front: Vec<Point>,
    /// Every feasible point judged (nominal constraints, and robust where swept and kept), in
    /// search order; a superset of the front.
    pub feasible: Vec<Point>,
    /// Index into `front` of the point the objective picks (None: the front is empty).
    pub pick: Option<usize>,
}

/// What judging one tuning gave.
enum Verdict {
    NotDesignable,
    Unstable,
    TooNoisy,
    ShortOfMargin,
    Feasible(Point),
}

fn judge(
    base: &DesignSpec,
    c: &Constraints,
    tuning: (f64, f64, Option<usize>, Cancel),
    refined: bool,
) -> Result<(Verdict, Option<Design>), DesignError> {
    let (lambda_s, lambda_d_s, qd_order, cancel) = tuning;
    let spec = DesignSpec {
        lambda: lambda_s,
        lambda_d: lambda_d_s,
        qd_order: qd_order.or(base.qd_order),
        cancel,
        ..base.clone()
    };
    let design = match Design::new(&spec) {
        Ok(d) => d,
        Err(_) => return Ok((Verdict::NotDesignable, None)),
    };
    let report = validate(&design);
    if !report.stable {
        return Ok((Verdict::Unstable, None));
    }
    // NaN is too noisy.
    if design.noise_amplification.is_nan()
        || design.noise_amplification > c.max_noise_amplification
        || c.max_noise_gain
            .is_some_and(|g| design.noise_gain_peak.is_nan() || design.noise_gain_peak > g)
    {
        return Ok((Verdict::TooNoisy, None));
    }
    let m = &report.margins;
    let pm_ok = m
        .phase_margin_deg
        .is_some_and(|pm| pm >= c.min_phase_margin_deg);
    let gm_ok = m.gain_margin_db.is_none_or(|gm| gm >= c.min_gain_margin_db);
    if !(pm_ok && gm_ok) {
        return Ok((Verdict::ShortOfMargin, None));
    }
    let figs = simulate_each(&design, &Scenario::default(), |_| Ok::<(), DesignError>(()))?;
    if figs.diverged_at_s.is_some() || !figs.iae_after_disturbance.is_finite() {
        return Ok((Verdict::Unstable, None));
    }
    let point = Point {
        lambda_s,
        lambda_d_s,
        qd_order: (spec.structure == Structure::TwoDof)
            .then_some(qd_order)
            .flatten(),
        cancel,
        noise_amplification: design.noise_amplification,
        noise_gain_peak: design.noise_gain_peak,
        iae_after_load: figs.iae_after_disturbance,
        recovery_time_s: figs.recovery_time_s,
        phase_margin_deg: m.phase_margin_deg,
        gain_margin_db: m.gain_margin_db,
        u_peak: figs.u_peak,
        robust_spectral_radius: None,
        refined,
    };
    Ok((Verdict::Feasible(point), Some(design)))
}

/// True when `a` beats `b`: no worse in both noise gain and IAE, better in one.
pub fn dominates(a: &Point, b: &Point) -> bool {
    a.noise_gain_peak <= b.noise_gain_peak
        && a.iae_after_load <= b.iae_after_load
        && (a.noise_gain_peak < b.noise_gain_peak || a.iae_after_load < b.iae_after_load)
}

/// The non-dominated points of `pts` (indices), by increasing noise gain; of points with the
/// same two figures only the first is kept.
pub fn pareto_front(pts: &[Point]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..pts.len())
        .filter(|&i| !pts.iter().any(|q| dominates(q, &pts[i])))
        .collect();
    idx.sort_by(|&a, &b| {
        pts[a]
            .noise_gain_peak
            .total_cmp(&pts[b].noise_gain_peak)
            .then(a.cmp(&b))
    });
    idx.dedup_by(|b, a| {
        pts[*a].noise_gain_peak == pts[*b].noise_gain_peak
            && pts[*a].iae_after_load == pts[*b].iae_after_load
    });
    idx
}

/// The front of the points that pass `check` (Some: the worst spectral radius over the set;
/// None: unstable somewhere), checking lazily: the front of what is left is computed, its
/// unchecked points are checked, the failing ones dropped, until every front point has passed.
/// A point off that front is beaten by a passing front point (dominance is transitive), so its
/// own verdict cannot change the front. `check` caches its verdicts itself.
fn lazy_front<T>(
    pts: &mut Vec<Point>,
    designs: &mut Vec<T>,
    mut check: impl FnMut(&Point, &T) -> Result<Option<f64>, DesignError>,
) -> Result<(), DesignError> {
    loop {
        let front = pareto_front(pts);
        let mut dropped = Vec::new();
        for &i in &front {
            match check(&pts[i], &designs[i])? {
                Some(rho) => pts[i].robust_spectral_radius = Some(rho),
                None => dropped.push(i),
            }
        }
        if dropped.is_empty() {
            return Ok(());
        }
        dropped.sort_unstable();
        for &i in dropped.iter().rev() {
            pts.remove(i);
            designs.remove(i);
        }
    }
}

/// [`lazy_front`] with the sweep over `set` as the check, cached by tuning in `swept`.
fn robust_front(
    pts: &mut Vec<Point>,
    designs: &mut Vec<Design>,
    set: &UncertaintySet,
    swept: &mut std::collections::HashMap<Key, Option<f64>>,
    counts: &mut Counts,
) -> Result<(), DesignError> {
    lazy_front(pts, designs, |p, d| {
        if let Some(v) = swept.get(&p.key()) {
            return Ok(*v);
        }
        let r = robust::sweep(d, set)?;
        counts.robust_swept += 1;
        let v = r
            .all_stable
            .then_some(r.worst.spectral_radius.value.unwrap_or(f64::NAN));
        if v.is_none() {
            counts.robust_unstable += 1;
        }
        swept.insert(p.key(), v);
        Ok(v)
    })
}

/// Runs the search (see the module doc) with the plant, model, structure and rate of `base`.
pub fn tune(
    base: &DesignSpec,
    constraints: &Constraints,
    grid: &Grid,
    objective: Objective,
) -> Result<TuneReport, DesignError> {
    constraints.check()?;
    grid.check()?;
    let lambdas = grid.lambdas_s();
    let two_dof = base.structure == Structure::TwoDof;
    let axis = |fixed: Option<f64>| fixed.map_or(lambdas.clone(), |v| vec![v]);
    let lambda_axis = axis(grid.fixed_lambda_s);
    let lambda_d_axis = if two_dof {
        axis(grid.fixed_lambda_d_s)
    } else {
        vec![base.lambda_d]
    };
    let orders: Vec<Option<usize>> = match (two_dof, grid.fixed_qd_order) {
        (false, _) => vec![None],
        (true, Some(n)) => vec![Some(n)],
        (true, None) => grid.qd_orders.iter().map(|&n| Some(n)).collect(),
    };
    let cancels = match (two_dof, grid.fixed_cancel) {
        (false, _) => vec![base.cancel],
        (true, Some(c)) => vec![c],
        (true, None) => vec![Cancel::All, Cancel::Slowest],
    };
    let mut counts = Counts::default();
    let mut pts = Vec::new();
    let mut designs = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let mut run = |t: (f64, f64, Option<usize>, Cancel),
                   refined: bool,
                   pts: &mut Vec<Point>,
                   designs: &mut Vec<Design>,
                   counts: &mut Counts|
     -> Result<(), DesignError> {
        if !seen.insert((t.0.to_bits(), t.1.to_bits(), t.2, t.3 == Cancel::All)) {
            return Ok(());
        }
        counts.judged += 1;
        counts.refined += usize::from(refined);
        match judge(base, constraints, t, refined)? {
            (Verdict::NotDesignable, _) => counts.not_designable += 1,
            (Verdict::Unstable, _) => counts.unstable += 1,
            (Verdict::TooNoisy, _) => counts.too_noisy += 1,
            (Verdict::ShortOfMargin, _) => counts.short_of_margin += 1,
            (Verdict::Feasible(p), Some(d)) => {
                counts.nominal_feasible += 1;
                pts.push(p);
                designs.push(d);
            }
            (Verdict::Feasible(_), None) => unreachable!("a feasible point has its design"),
        }
        Ok(())
    };
    for &cancel in &cancels {
        for &n in &orders {
            for &l in &lambda_axis {
                for &ld in &lambda_d_axis {
                    run(
                        (l, ld, n, cancel),
                        false,
                        &mut pts,
                        &mut designs,
                        &mut counts,
                    )?;
                }
            }
        }
    }
    let mut swept = std::collections::HashMap::new();
    if let Some(set) = &constraints.robust {
        robust_front(&mut pts, &mut designs, set, &mut swept, &mut counts)?;
    }
    if grid.refine {
        let half = grid.step().sqrt();
        let grid_front: Vec<Point> = pareto_front(&pts)
            .into_iter()
            .map(|i| pts[i].clone())
            .collect();
        let moves_l: &[f64] = if grid.fixed_lambda_s.is_some() {
            &[1.0]
        } else {
            &[1.0 / half, 1.0, half]
        };
        let moves_ld: &[f64] = if !two_dof || grid.fixed_lambda_d_s.is_some() {
            &[1.0]
        } else {
            &[1.0 / half, 1.0, half]
        };
        for p in &grid_front {
            for &fl in moves_l {
                for &fd in moves_ld {
                    if fl == 1.0 && fd == 1.0 {
                        continue;
                    }
                    let ld = if two_dof {
                        sig3(p.lambda_d_s * fd)
                    } else {
                        p.lambda_d_s
                    };
                    let t = (sig3(p.lambda_s * fl), ld, p.qd_order, p.cancel);
                    run(t, true, &mut pts, &mut designs, &mut counts)?;
                }
            }
        }
        if let Some(set) = &constraints.robust {
            robust_front(&mut pts, &mut designs, set, &mut swept, &mut counts)?;
        }
    }
    let front: Vec<Point> = pareto_front(&pts)
        .into_iter()
        .map(|i| pts[i].clone())
        .collect();
    let pick = pick(&front, objective);
    Ok(TuneReport {
        base: base.clone(),
        constraints: constraints.clone(),
        grid: grid.clone(),
        grid_lambdas_s: lambdas,
        objective,
        objective_rule: objective_rule(objective).into(),
        counts,
        front,
        feasible: pts,
        pick,
    })
}

/// The objective's rule in words.
pub fn objective_rule(o: Objective) -> &'static str {
    match o {
        Objective::LoadIae => "lowest IAE after the load on the front (ties: lower noise gain)",
        Objective::Recovery => {
            "fastest recovery to 2 % after the load on the front (ties: lower IAE)"
        }
        Objective::Weighted => {
            "lowest J = IAE/IAE_min + noise_gain/noise_gain_min, minima over the front"
        }
    }
}

/// The index into `front` the objective picks.
pub fn pick(front: &[Point], o: Objective) -> Option<usize> {
    let by = |key: &dyn Fn(&Point) -> (f64, f64)| {
        (0..front.len()).min_by(|&a, &b| {
            let (ka, kb) = (key(&front[a]), key(&front[b]));
            ka.0.total_cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
        })
    };
    match o {
        Objective::LoadIae => by(&|p| (p.iae_after_load, p.noise_gain_peak)),
        Objective::Recovery => {
            by(&|p| (p.recovery_time_s.unwrap_or(f64::INFINITY), p.iae_after_load))
        }
        Objective::Weighted => {
            let iae_min = front
                .iter()
                .map(|p| p.iae_after_load)
                .fold(f64::INFINITY, f64::min);
            let n_min = front
                .iter()
                .map(|p| p.noise_gain_peak)
                .fold(f64::INFINITY, f64::min);
            by(&|p| {
                (
                    p.iae_after_load / iae_min + p.noise_gain_peak / n_min,
                    p.iae_after_load,
                )
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(noise: f64, iae: f64) -> Point {
        Point {
            lambda_s: 1.0,
            lambda_d_s: 1.0,
            qd_order: Some(2),
            cancel: Cancel::Slowest,
            noise_amplification: 1.0,
            noise_gain_peak: noise,
            iae_after_load: iae,
            recovery_time_s: None,
            phase_margin_deg: None,
            gain_margin_db: None,
            u_peak: 0.0,
            robust_spectral_radius: None,
            refined: false,
        }
    }

    #[test]
    fn the_front_keeps_exactly_the_non_dominated_points() {
        let pts = vec![
            pt(1.0, 5.0),
            pt(2.0, 3.0),
            pt(2.0, 4.0), // dominated by (2, 3)
            pt(3.0, 3.0), // dominated by (2, 3)
            pt(4.0, 1.0),
            pt(0.5, 9.0),
            pt(1.0, 5.0), // a duplicate of the first
        ];
        assert_eq!(pareto_front(&pts), vec![5, 0, 1, 4]);
    }

    #[test]
    fn objectives_pick_as_their_rule_says() {
        let mut front = vec![pt(1.0, 4.0), pt(2.0, 2.0), pt(4.0, 1.0)];
        front[0].recovery_time_s = Some(3.0);
        front[2].recovery_time_s = Some(5.0);
        assert_eq!(pick(&front, Objective::LoadIae), Some(2));
        assert_eq!(pick(&front, Objective::Recovery), Some(0));
        // J = 4 + 1 = 5, 2 + 2 = 4, 1 + 4 = 5.
        assert_eq!(pick(&front, Objective::Weighted), Some(1));
        assert_eq!(pick(&[], Objective::LoadIae), None);
    }

    #[test]
    fn the_lazy_robust_front_is_the_front_of_every_robust_point() {
        // A set with a long delay, so that some nominally feasible front points fail it.
        let set = UncertaintySet {
            delay_samples: 40,
            ..UncertaintySet::default()
        };
        let base = crate::imc::Preset::Recommended.spec();
        let grid = Grid {
            range_s: (0.5, 2.0),
            points: 3,
            qd_orders: vec![2],
            refine: false,
            fixed_cancel: Some(Cancel::Slowest),
            ..Grid::default()
        };
        let nominal = Constraints {
            max_noise_amplification: 20.0,
            max_noise_gain: None,
            min_phase_margin_deg: 30.0,
            min_gain_margin_db: 3.0,
            robust: None,
        };
        let robust = Constraints {
            robust: Some(set.clone()),
            ..nominal.clone()
        };
        let all = tune(&base, &nominal, &grid, Objective::LoadIae).unwrap();
        let lazy = tune(&base, &robust, &grid, Objective::LoadIae).unwrap();
        let stable: Vec<Point> = all
            .feasible
            .iter()
            .filter(|p| {
                let d = Design::new(&DesignSpec {
                    lambda: p.lambda_s,
                    lambda_d: p.lambda_d_s,
                    qd_order: p.qd_order,
                    cancel: p.cancel,
                    ..base.clone()
                })
                .unwrap();
                robust::sweep(&d, &set).unwrap().all_stable
            })
            .cloned()
            .collect();
        assert!(
            lazy.counts.robust_unstable > 0 && stable.len() < all.feasible.len(),
            "the set must bite: {:?}",
            lazy.counts
        );
        assert!(
            lazy.counts.robust_swept < all.feasible.len(),
            "{:?}",
            lazy.counts
        );
        let want: Vec<(f64, f64)> = pareto_front(&stable)
            .into_iter()
            .map(|i| (stable[i].lambda_s, stable[i].lambda_d_s))
            .collect();
        let got: Vec<(f64, f64)> = lazy
            .front
            .iter()
            .map(|p| (p.lambda_s, p.lambda_d_s))
            .collect();
        assert!(!want.is_empty());
        assert_eq!(got, want);
    }

    #[test]
    fn the_lazy_front_finds_points_that_only_a_failed_front_point_hid() {
        // (1, 1) beats (2, 2), which beats (3, 3); (1, 1) and (2, 2) fail: (3, 3) is the
        // front, found only on the third round. (0.5, 9) passes and stays throughout.
        let mut pts = vec![pt(3.0, 3.0), pt(2.0, 2.0), pt(1.0, 1.0), pt(0.5, 9.0)];
        let mut tags = vec![3, 2, 1, 0];
        let mut checked = Vec::new();
        lazy_front(&mut pts, &mut tags, |_, &t| {
            checked.push(t);
            Ok((t == 3 || t == 0).then_some(0.5))
        })
        .unwrap();
        assert_eq!(tags, vec![3, 0]);
        let front: Vec<(f64, f64)> = pareto_front(&pts)
            .into_iter()
            .map(|i| (pts[i].noise_gain_peak, pts[i].iae_after_load))
            .collect();
        assert_eq!(front, vec![(0.5, 9.0), (3.0, 3.0)]);
        assert!(pts.iter().all(|p| p.robust_spectral_radius == Some(0.5)));
        // Each round checks the front of what is left (the caller caches repeats).
        assert_eq!(checked, vec![0, 1, 0, 2, 0, 3]);
    }

    #[test]
    fn grid_values_are_log_spaced_and_rounded_to_what_is_printed() {
        let g = Grid::default();
        assert_eq!(
            g.lambdas_s(),
            vec![0.25, 0.354, 0.5, 0.707, 1.0, 1.41, 2.0, 2.83, 4.0]
        );
        assert_eq!(sig3(1234.5), 1230.0);
        assert_eq!(sig3(0.0123456), 0.0123);
    }
}
