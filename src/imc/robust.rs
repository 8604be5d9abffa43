//! Robustness: a design (made on its nominal model) judged against every corner of an
//! uncertainty set of the *full* plant in the loop.
//!
//! The set moves four things a real vehicle moves with speed, load and road:
//!
//! - the DC gain, by a factor 1 +- `gain_pct` / 100 (the whole plant is scaled);
//! - the natural frequency w_n of the plant's lightly damped pair (the complex pole pair with
//!   the smallest damping ratio, found by factoring the denominator) by 1 +- `freq_pct` / 100;
//! - that pair's damping ratio zeta by a factor (1 + `damping_pct` / 100)^(+-1): the default
//!   100 % is x0.5..x2;
//! - a transport delay of 0..`delay_samples` loop periods between the command and the plant.
//!
//! The pair's factor s^2 + 2 zeta w_n s + w_n^2 of the denominator is replaced by
//! s^2 + 2 zeta' w_n' s + w_n'^2 and the numerator scaled by w_n'^2 / w_n^2, so the frequency
//! and damping move without moving the DC gain: each axis of the box is one effect. A plant
//! with no complex pair is swept over gain and delay only (the report says so).
//!
//! The points judged are the corners of the box (2 levels per axis that moves, so 16 for the
//! default set) and its centre: the nominal plant with the daemon's own one-sample delay
//! ([`DAEMON_DELAY_SAMPLES`]), or none when `delay_samples` is 0. Intermediate points are not
//! judged. Each point gets the verdict of the discrete loop the daemon runs
//! ([`DiscreteLoop`]: Tustin controller at the rate, ZOH plant, the delay), the margins of
//! L(jw) e^{-jw theta} ([`margins_of`]), the IAE after the unit load and the recovery of the
//! thesis scenario ([`simulate_each`], with the delay), and the peak gain from speed noise
//! to the command with that plant ([`peak_of`]).

use std::fmt;

use num_complex::Complex64;
use serde::Serialize;

use super::closed_loop::loop_gain;
use super::design::Design;
use super::discrete_loop::{DiscreteLoop, DAEMON_DELAY_SAMPLES};
use super::noise::peak_of;
use super::simulate::{simulate_each, Scenario, MAX_DELAY_SAMPLES};
use super::validate::{margins_of, z_num, Margins};
use super::DesignError;
use crate::lti::{Poly, Tf};

/// The box of plants a design must be stable on.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct UncertaintySet {
    /// DC gain range, +- percent (0..100).
    pub gain_pct: f64,
    /// Natural frequency range of the lightly damped pair, +- percent (0..100).
    pub freq_pct: f64,
    /// Damping ratio range of the pair: x(1 + pct/100)^(+-1), percent (>= 0).
    pub damping_pct: f64,
    /// Largest transport delay, loop periods (the sweep takes 0 and this).
    pub delay_samples: usize,
}

impl Default for UncertaintySet {
    /// +-20 % gain, +-20 % frequency, damping x0.5..x2, 0..2 samples of delay.
    fn default() -> Self {
        UncertaintySet {
            gain_pct: 20.0,
            freq_pct: 20.0,
            damping_pct: 100.0,
            delay_samples: 2,
        }
    }
}

/// The most delay samples a sweep may ask for (the discrete loop has one state per sample).
pub const MAX_SWEEP_DELAY_SAMPLES: usize = 1000;

impl UncertaintySet {
    /// Checks the ranges; each error is one line naming the flag's quantity.
    pub fn check(&self) -> Result<(), DesignError> {
        let bad = |m: String| Err(DesignError::Parameter(m));
        for (what, v) in [("gain", self.gain_pct), ("frequency", self.freq_pct)] {
            if !(v.is_finite() && (0.0..100.0).contains(&v)) {
                return bad(format!(
                    "{what} uncertainty {v} % must be at least 0 and below 100 %"
                ));
            }
        }
        if !(self.damping_pct.is_finite() && (0.0..=10_000.0).contains(&self.damping_pct)) {
            return bad(format!(
                "damping uncertainty {} % must be within 0..=10000 %",
                self.damping_pct
            ));
        }
        if self.delay_samples > MAX_SWEEP_DELAY_SAMPLES.min(MAX_DELAY_SAMPLES) {
            return bad(format!(
                "delay of {} samples is above the limit of {MAX_SWEEP_DELAY_SAMPLES}",
                self.delay_samples
            ));
        }
        Ok(())
    }
}

/// The plant's lightly damped pair: the complex pole pair with the smallest damping ratio.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LightPair {
    /// Natural frequency |p|, rad/s.
    pub wn_rad_s: f64,
    /// Damping ratio -Re p / |p|.
    pub zeta: f64,
    /// The pole with Im p > 0: [re, im].
    pub pole: [f64; 2],
}

/// The complex pole pair of `plant` with the smallest damping ratio (None: every pole is real).
pub fn lightly_damped_pair(plant: &Tf) -> Option<LightPair> {
    plant
        .poles()
        .into_iter()
        .filter(|p| p.im > 1e-9 * (1.0 + p.norm()))
        .map(|p| LightPair {
            wn_rad_s: p.norm(),
            zeta: -p.re / p.norm(),
            pole: [p.re, p.im],
        })
        .min_by(|a, b| a.zeta.total_cmp(&b.zeta))
}

/// One plant of the set, as factors of the nominal plant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Perturbation {
    /// DC gain factor.
    pub gain: f64,
    /// Natural frequency factor of the pair.
    pub freq: f64,
    /// Damping ratio factor of the pair.
    pub damping: f64,
    /// Transport delay, loop periods.
    pub delay_samples: usize,
}

impl Perturbation {
    /// The nominal plant with `delay_samples` of delay.
    pub fn nominal(delay_samples: usize) -> Perturbation {
        Perturbation {
            gain: 1.0,
            freq: 1.0,
            damping: 1.0,
            delay_samples,
        }
    }

    /// A short name: "gain +20% freq -20% damping x0.50 delay 2".
    pub fn name(&self) -> String {
        let pct = |f: f64| format!("{:+.0}%", (f - 1.0) * 100.0);
        format!(
            "gain {} freq {} damping x{:.2} delay {}",
            pct(self.gain),
            pct(self.freq),
            self.damping,
            self.delay_samples
        )
    }
}

/// `plant` moved by `p` (the delay is not part of the transfer function; see the module doc).
pub fn perturbed_plant(
    plant: &Tf,
    pair: Option<&LightPair>,
    p: &Perturbation,
) -> Result<Tf, DesignError> {
    let moved = p.freq != 1.0 || p.damping != 1.0;
    let (num, den) = match pair {
        Some(pair) if moved => {
            let (wn, z) = (pair.wn_rad_s, pair.zeta);
            let old = Poly::from_descending(&[1.0, 2.0 * z * wn, wn * wn]);
            let (rest, _) = plant.den().div_rem(&old)?;
            let (wn2, z2) = (wn * p.freq, z * p.damping);
            let new = Poly::from_descending(&[1.0, 2.0 * z2 * wn2, wn2 * wn2]);
            (plant.num().scale(p.freq * p.freq), &rest * &new)
        }
        None if moved => {
            return Err(DesignError::Parameter(
                "the plant has no complex pole pair to move".into(),
            ))
        }
        _ => (plant.num().clone(), plant.den().clone()),
    };
    Ok(Tf::new(num.scale(p.gain), den)?)
}

/// The figures of one plant of the set.
#[derive(Clone, Debug, Serialize)]
pub struct Corner {
    /// Its name ([`Perturbation::name`]; "nominal" for the centre).
    pub name: String,
    /// What was moved.
    pub perturbation: Perturbation,
    /// The plant in the loop, descending coefficients.
    pub plant_num: Vec<f64>,
    /// Its denominator.
    pub plant_den: Vec<f64>,
    /// max |z| of the discrete loop the daemon runs, with this delay: below 1 is stable.
    pub spectral_radius: f64,
    /// True when the spectral radius is below 1.
    pub stable: bool,
    /// Margins of L(jw) e^{-jw theta} (meaningful only when stable).
    pub margins: Margins,
    /// IAE after the unit load of the thesis scenario (load at 45 s, 90 s), m.
    pub iae_after_load: f64,
    /// Recovery to within 2 % after the load, s (None: not within the run).
    pub recovery_time_s: Option<f64>,
    /// Peak |u/n(jw)| = |Q Q_D / (1 + Q Q_D (G e^{-jw theta} - G_m))|: command (plant units)
    /// per m/s of speed noise, with this plant in the loop.
    pub noise_gain_peak: f64,
    /// When the simulated run diverged, s.
    pub diverged_at_s: Option<f64>,
}

/// Judges `design` against one plant of the set.
pub fn evaluate(
    design: &Design,
    pair: Option<&LightPair>,
    p: Perturbation,
    name: String,
) -> Result<Corner, DesignError> {
    let plant = perturbed_plant(&design.plant, pair, &p)?;
    let d = Design {
        plant,
        ..design.clone()
    };
    let spectral_radius = DiscreteLoop::new(&d, p.delay_samples)?.spectral_radius()?;
    let theta_s = p.delay_samples as f64 * d.period_s();
    let delay = move |w: f64| Complex64::from_polar(1.0, -w * theta_s);
    let margins = margins_of(&|w| loop_gain(&d, w) * delay(w));
    let noise = |w: f64| {
        let qqd = d.q.freq_response(w) * d.qd_or_one().freq_response(w);
        let mismatch = d.plant.freq_response(w) * delay(w) - d.model.freq_response(w);
        (qqd / (1.0 + qqd * mismatch)).norm()
    };
    // As w -> inf the strictly proper plant vanishes: u/n -> Q Q_D / (1 - Q Q_D G_m).
    let high = {
        let ff = d.feedback_filter();
        let lead = |t: &Tf| {
            if t.relative_degree() == 0 {
                t.num().leading() / t.den().leading()
            } else {
                0.0
            }
        };
        let (h, m) = (lead(&ff), lead(&d.model));
        let v = (h / (1.0 - h * m)).abs();
        v.is_finite().then_some(v)
    };
    let noise_gain_peak = peak_of(&noise, high);
    let sc = Scenario {
        delay_samples: p.delay_samples,
        ..Scenario::default()
    };
    let figs = simulate_each(&d, &sc, |_| Ok::<(), DesignError>(()))?;
    Ok(Corner {
        name,
        perturbation: p,
        plant_num: d.plant.num().descending(),
        plant_den: d.plant.den().descending(),
        spectral_radius,
        // NaN is not stable.
        stable: spectral_radius < 1.0,
        margins,
        iae_after_load: figs.iae_after_disturbance,
        recovery_time_s: figs.recovery_time_s,
        noise_gain_peak,
        diverged_at_s: figs.diverged_at_s,
    })
}

/// The worst value of one figure over the set, and where it is.
#[derive(Clone, Debug, Serialize)]
pub struct WorstOf {
    /// The corner.
    pub corner: String,
    /// The value (None: the figure does not exist there, e.g. no phase crossover, or never
    /// recovered).
    pub value: Option<f64>,
}

/// The worst case of each figure.
#[derive(Clone, Debug, Serialize)]
pub struct Worst {
    /// Largest spectral radius.
    pub spectral_radius: WorstOf,
    /// Smallest phase margin, deg.
    pub phase_margin_deg: Option<WorstOf>,
    /// Smallest (upper) gain margin, dB.
    pub gain_margin_db: Option<WorstOf>,
    /// Largest IAE after the load, m (value None: a run diverged).
    pub iae_after_load: WorstOf,
    /// Longest recovery, s (value None: a corner never recovers within the run).
    pub recovery_time_s: WorstOf,
    /// Largest noise-to-command gain.
    pub noise_gain_peak: WorstOf,
}

/// The sweep's result.
#[derive(Clone, Debug, Serialize)]
pub struct RobustReport {
    /// The set swept.
    pub set: UncertaintySet,
    /// The plant's lightly damped pair (None: no complex pair; gain and delay only).
    pub pair: Option<LightPair>,
    /// The centre of the box.
    pub nominal: Corner,
    /// The corners of the box.
    pub corners: Vec<Corner>,
    /// The worst case of each figure over the corners and the centre.
    pub worst: Worst,
    /// True when every corner and the centre is stable.
    pub all_stable: bool,
}

/// Two levels for an axis that moves, one for one that does not.
fn levels(lo: f64, hi: f64) -> Vec<f64> {
    if lo == hi {
        vec![lo]
    } else {
        vec![lo, hi]
    }
}

/// Sweeps `design` over the corners and the centre of `set`.
pub fn sweep(design: &Design, set: &UncertaintySet) -> Result<RobustReport, DesignError> {
    set.check()?;
    let pair = lightly_damped_pair(&design.plant);
    let g = set.gain_pct / 100.0;
    let (freqs, dampings) = match pair {
        Some(_) => {
            let f = set.freq_pct / 100.0;
            let z = 1.0 + set.damping_pct / 100.0;
            (levels(1.0 - f, 1.0 + f), levels(1.0 / z, z))
        }
        None => (vec![1.0], vec![1.0]),
    };
    let delays: Vec<usize> = if set.delay_samples == 0 {
        vec![0]
    } else {
        vec![0, set.delay_samples]
    };
    let mut corners = Vec::new();
    for &gain in &levels(1.0 - g, 1.0 + g) {
        for &freq in &freqs {
            for &damping in &dampings {
                for &delay_samples in &delays {
                    let p = Perturbation {
                        gain,
                        freq,
                        damping,
                        delay_samples,
                    };
                    corners.push(evaluate(design, pair.as_ref(), p, p.name())?);
                }
            }
        }
    }
    let centre = Perturbation::nominal(DAEMON_DELAY_SAMPLES.min(set.delay_samples));
    let nominal = evaluate(design, pair.as_ref(), centre, "nominal".into())?;
    let all: Vec<&Corner> = corners.iter().chain(std::iter::once(&nominal)).collect();
    let worst = worst(&all);
    Ok(RobustReport {
        set: set.clone(),
        pair,
        all_stable: all.iter().all(|c| c.stable),
        nominal,
        corners,
        worst,
    })
}

fn worst(all: &[&Corner]) -> Worst {
    let pick = |key: &dyn Fn(&Corner) -> f64| -> &Corner {
        all.iter()
            .copied()
            .max_by(|a, b| key(a).total_cmp(&key(b)))
            .expect("the set has a centre")
    };
    let of = |c: &Corner, v: Option<f64>| WorstOf {
        corner: c.name.clone(),
        value: v,
    };
    let smallest = |get: &dyn Fn(&Margins) -> Option<f64>| {
        all.iter()
            .filter_map(|c| get(&c.margins).map(|v| (c, v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(c, v)| of(c, Some(v)))
    };
    let rho = pick(&|c| nan_high(c.spectral_radius));
    let iae = pick(&|c| {
        if c.diverged_at_s.is_some() {
            f64::INFINITY
        } else {
            nan_high(c.iae_after_load)
        }
    });
    let rec = pick(&|c| c.recovery_time_s.unwrap_or(f64::INFINITY));
    let noise = pick(&|c| nan_high(c.noise_gain_peak));
    Worst {
        spectral_radius: of(rho, Some(rho.spectral_radius)),
        phase_margin_deg: smallest(&|m| m.phase_margin_deg),
        gain_margin_db: smallest(&|m| m.gain_margin_db),
        iae_after_load: of(
            iae,
            iae.diverged_at_s.is_none().then_some(iae.iae_after_load),
        ),
        recovery_time_s: of(rec, rec.recovery_time_s),
        noise_gain_peak: of(noise, Some(noise.noise_gain_peak)),
    }
}

/// NaN ranks as the worst.
fn nan_high(x: f64) -> f64 {
    if x.is_nan() {
        f64::INFINITY
    } else {
        x
    }
}

impl RobustReport {
    /// The corners (or the centre) that are unstable.
    pub fn unstable(&self) -> Vec<&Corner> {
        self.corners
            .iter()
            .chain(std::iter::once(&self.nominal))
            .filter(|c| !c.stable)
            .collect()
    }

    /// One line: "robust: stable at all 17 points ..." or "UNSTABLE at ...".
    pub fn verdict(&self) -> String {
        let n = self.corners.len() + 1;
        let bad = self.unstable();
        if bad.is_empty() {
            format!(
                "robust: stable at all {n} points of the uncertainty set (worst spectral radius {} at {})",
                z_num(self.worst.spectral_radius.value.unwrap_or(f64::NAN)),
                self.worst.spectral_radius.corner
            )
        } else {
            let names: Vec<String> = bad
                .iter()
                .map(|c| format!("{} (spectral radius {})", c.name, z_num(c.spectral_radius)))
                .collect();
            format!(
                "UNSTABLE at {} of {n} points of the uncertainty set: {}",
                bad.len(),
                names.join("; ")
            )
        }
    }

    /// What the sweep moved, in one line.
    pub fn set_line(&self) -> String {
        let s = &self.set;
        let pair = match &self.pair {
            Some(p) => format!(
                "frequency +-{}% and damping x{:.3}..x{:.3} of the lightly damped pair w_n = {:.4} rad/s, zeta = {:.4}",
                s.freq_pct,
                1.0 / (1.0 + s.damping_pct / 100.0),
                1.0 + s.damping_pct / 100.0,
                p.wn_rad_s,
                p.zeta
            ),
            None => "the plant has no complex pole pair: gain and delay only".into(),
        };
        format!(
            "uncertainty set: DC gain +-{}%, {pair}, delay 0..{} samples; corners of the box and its centre",
            s.gain_pct, s.delay_samples
        )
    }
}

fn opt(x: Option<f64>, prec: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.prec$}"))
}

impl fmt::Display for RobustReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.set_line())?;
        writeln!(
            f,
            "{:<44} {:>8} {:>10} {:>7} {:>7} {:>9} {:>9} {:>8}",
            "point", "stable", "radius", "PM deg", "GM dB", "IAE m", "recov s", "noise"
        )?;
        for c in self.corners.iter().chain(std::iter::once(&self.nominal)) {
            let (iae, rec) = match c.diverged_at_s {
                Some(_) => ("diverged".to_string(), "-".to_string()),
                None => (
                    format!("{:.3}", c.iae_after_load),
                    c.recovery_time_s
                        .map_or(">run".into(), |t| format!("{t:.2}")),
                ),
            };
            writeln!(
                f,
                "{:<44} {:>8} {:>10} {:>7} {:>7} {:>9} {:>9} {:>8.3}",
                c.name,
                if c.stable { "yes" } else { "UNSTABLE" },
                format!("{:.6}", c.spectral_radius),
                opt(c.margins.phase_margin_deg, 1),
                opt(c.margins.gain_margin_db, 2),
                iae,
                rec,
                c.noise_gain_peak
            )?;
        }
        let w = &self.worst;
        let line = |f: &mut fmt::Formatter<'_>, what: &str, x: Option<&WorstOf>, prec: usize| {
            let none = if what.starts_with("IAE") {
                "diverged"
            } else {
                "never (not within the run)"
            };
            match x {
                Some(x) => writeln!(
                    f,
                    "worst {what}: {} at {}",
                    x.value.map_or(none.into(), |v| format!("{v:.prec$}")),
                    x.corner
                ),
                None => writeln!(f, "worst {what}: none at any point"),
            }
        };
        line(f, "spectral radius", Some(&w.spectral_radius), 6)?;
        line(f, "phase margin (deg)", w.phase_margin_deg.as_ref(), 2)?;
        line(f, "gain margin (dB)", w.gain_margin_db.as_ref(), 2)?;
        line(f, "IAE after the load (m)", Some(&w.iae_after_load), 4)?;
        line(f, "recovery (s)", Some(&w.recovery_time_s), 2)?;
        line(
            f,
            "noise gain (plant units per m/s)",
            Some(&w.noise_gain_peak),
            3,
        )?;
        writeln!(f, "{}", self.verdict())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imc::closed_loop::ClosedLoop;
    use crate::imc::models::{self, LISTING_DEN, LISTING_NUM};
    use crate::imc::spec::{DesignSpec, ModelChoice, Preset, Structure};
    use crate::imc::validate::margins;
    use std::f64::consts::PI;

    /// 1-DOF IMC with the plant equal to the listing model (given by coefficients), at 100 Hz.
    /// The filter is first order (relative degree 1), so C = F/(G_m (1 - F)) and the nominal
    /// loop is L = 1/(lambda s): with a delay theta, L = e^{-s theta}/(lambda s), whose phase
    /// margin is 90 deg - theta/lambda rad, whose gain margin is pi lambda/(2 theta) (phase
    /// crossover at w = pi/(2 theta)) and whose delay margin is pi lambda / 2.
    fn listing_1dof(lambda: f64) -> Design {
        Design::new(&DesignSpec {
            plant_num: Some(LISTING_NUM.to_vec()),
            plant_den: Some(LISTING_DEN.to_vec()),
            model: ModelChoice::Listing,
            structure: Structure::OneDof,
            lambda,
            ..Preset::Recommended.spec()
        })
        .unwrap()
    }

    fn corner(d: &Design, p: Perturbation) -> Corner {
        let pair = lightly_damped_pair(&d.plant);
        evaluate(d, pair.as_ref(), p, p.name()).unwrap()
    }

    #[test]
    fn the_pair_of_eq_4_9_moves_alone_and_the_dc_gain_by_the_gain_factor() {
        let g = models::full();
        let pair = lightly_damped_pair(&g).unwrap();
        // Eq 4.9's lightly damped pair: -0.0037041 +/- 0.24677j.
        assert!((pair.pole[0] + 0.0037041).abs() < 1e-6, "{pair:?}");
        assert!((pair.pole[1] - 0.24677).abs() < 1e-5, "{pair:?}");
        let p = Perturbation {
            gain: 1.2,
            freq: 0.8,
            damping: 2.0,
            delay_samples: 0,
        };
        let moved = perturbed_plant(&g, Some(&pair), &p).unwrap();
        let dc = moved.dc_gain().unwrap();
        assert!((dc - 1.2 * 0.0783 / 0.0424).abs() < 1e-9, "{dc}");
        let (wn, z) = (0.8 * pair.wn_rad_s, 2.0 * pair.zeta);
        let want_pair = Complex64::new(-z * wn, wn * (1.0 - z * z).sqrt());
        let poles = moved.poles();
        let near = |w: Complex64, set: &[Complex64]| {
            set.iter()
                .map(|p| (p - w).norm())
                .fold(f64::INFINITY, f64::min)
        };
        assert!(near(want_pair, &poles) < 1e-9, "{poles:?}");
        assert!(near(want_pair.conj(), &poles) < 1e-9, "{poles:?}");
        // The other two poles of eq 4.9 stay where they were.
        for q in g.poles().into_iter().filter(|q| q.im.abs() < 0.2) {
            assert!(near(q, &poles) < 1e-9, "{q} not in {poles:?}");
        }
        // The zeros do not move either.
        for q in g.zeros() {
            assert!(near(q, &moved.zeros()) < 1e-9);
        }
    }

    #[test]
    fn delay_margin_phase_and_gain_margins_match_the_closed_form() {
        let lambda = 0.2;
        let d = listing_1dof(lambda);
        let ts = d.period_s();
        // Delay margin pi lambda / 2 = 0.314 s = 31.4 samples; the ZOH adds about half a
        // sample, so the loop that runs crosses between 30 and 31: 29 is stable, 33 is not.
        assert!(corner(&d, Perturbation::nominal(29)).stable);
        let c = corner(&d, Perturbation::nominal(33));
        assert!(
            !c.stable && c.spectral_radius > 1.0,
            "{}",
            c.spectral_radius
        );
        for n in [0_usize, 5, 20, 29] {
            let theta = n as f64 * ts;
            let c = corner(&d, Perturbation::nominal(n));
            assert!(c.stable);
            let pm = c.margins.phase_margin_deg.unwrap();
            let want_pm = 90.0 - (theta / lambda).to_degrees();
            assert!((pm - want_pm).abs() < 1e-3, "{n}: {pm} vs {want_pm}");
            let wc = c.margins.gain_crossover_rad_s.unwrap();
            assert!((wc - 1.0 / lambda).abs() < 1e-6, "{wc}");
            match c.margins.gain_margin_db {
                None => assert_eq!(n, 0),
                Some(gm) => {
                    let want = 20.0 * (PI * lambda / (2.0 * theta)).log10();
                    assert!((gm - want).abs() < 1e-3, "{n}: {gm} vs {want}");
                }
            }
        }
        // With no delay and G = G_m the command sees -Q times the noise: the peak is Q's
        // high-frequency gain 1/(0.01353 lambda).
        let c = corner(&d, Perturbation::nominal(0));
        let want = 1.0 / (0.01353 * lambda);
        assert!(
            (c.noise_gain_peak - want).abs() < 1e-6 * want,
            "{}",
            c.noise_gain_peak
        );
        assert!((c.noise_gain_peak - d.noise_gain_peak).abs() < 1e-9 * want);
    }

    #[test]
    fn a_gain_above_the_nominal_gain_margin_is_unstable_and_below_it_stable() {
        // Designs with a finite upper gain margin (the recommended one has none).
        let finite_gm = DesignSpec {
            lambda: 1.5,
            lambda_d: 1.5,
            cancel: crate::imc::Cancel::Slowest,
            qd_order: None,
            ..Preset::Recommended.spec()
        };
        for spec in [
            finite_gm.clone(),
            DesignSpec {
                lambda_d: 0.5,
                ..finite_gm
            },
        ] {
            let d = Design::new(&spec).unwrap();
            let gm_db = margins(&d).gain_margin_db.expect("a finite gain margin");
            let k = 10f64.powf(gm_db / 20.0);
            let at = |gain: f64| {
                corner(
                    &d,
                    Perturbation {
                        gain,
                        ..Perturbation::nominal(0)
                    },
                )
            };
            assert!(at(0.97 * k).stable, "GM {gm_db} dB: x{} stable", 0.97 * k);
            let above = at(1.03 * k);
            assert!(!above.stable, "GM {gm_db} dB: x{} unstable", 1.03 * k);
        }
    }

    #[test]
    fn the_thesis_2dof_design_has_unstable_corners_as_the_characteristic_polynomial_says() {
        // The sweep's verdict (eigenvalues of the discrete loop) against the continuous
        // closed loop's characteristic polynomial with the moved plant, where the two are
        // clearly on one side of the boundary (no delay, |radius - 1| > 1e-4).
        let mut unstable = 0;
        let mut compared = 0;
        for preset in [Preset::Thesis1dof, Preset::Thesis2dof] {
            let d = Design::new(&preset.spec()).unwrap();
            let r = sweep(&d, &UncertaintySet::default()).unwrap();
            assert_eq!(r.corners.len(), 16);
            for c in r
                .corners
                .iter()
                .filter(|c| c.perturbation.delay_samples == 0)
            {
                let g = Tf::from_descending(&c.plant_num, &c.plant_den).unwrap();
                let cl = ClosedLoop::new(&Design {
                    plant: g,
                    ..d.clone()
                });
                let re_max = cl
                    .poles()
                    .iter()
                    .map(|p| p.re)
                    .fold(f64::NEG_INFINITY, f64::max);
                let s_re = c.spectral_radius.ln() / d.period_s();
                // The ZOH's half sample moves marginal cases: judge the clear ones only.
                if s_re.abs() > 0.02 && re_max.abs() > 0.02 {
                    assert_eq!(c.stable, re_max < 0.0, "{preset}: {}", c.name);
                    compared += 1;
                }
            }
            if preset == Preset::Thesis2dof {
                assert!(!r.all_stable);
                unstable = r.unstable().len();
                assert!(r.verdict().starts_with("UNSTABLE"));
                assert!(r
                    .verdict()
                    .contains("gain +20% freq +20% damping x0.50 delay 2"));
            } else {
                assert!(r.all_stable, "{}", r.verdict());
            }
        }
        assert!(unstable > 0);
        assert!(compared >= 8, "{compared}");
    }

    #[test]
    fn a_plant_with_no_complex_pair_is_swept_over_gain_and_delay_only() {
        let d = Design::new(&DesignSpec {
            plant_num: Some(vec![2.0]),
            plant_den: Some(vec![1.0, 3.0, 2.0]),
            ..Preset::Recommended.spec()
        })
        .unwrap();
        let r = sweep(&d, &UncertaintySet::default()).unwrap();
        assert!(r.pair.is_none());
        assert_eq!(r.corners.len(), 4);
        assert!(r.set_line().contains("no complex pole pair"));
        assert!(r
            .corners
            .iter()
            .all(|c| c.perturbation.freq == 1.0 && c.perturbation.damping == 1.0));
    }

    #[test]
    fn ranges_outside_the_set_are_refused() {
        for set in [
            UncertaintySet {
                gain_pct: 100.0,
                ..UncertaintySet::default()
            },
            UncertaintySet {
                freq_pct: f64::NAN,
                ..UncertaintySet::default()
            },
            UncertaintySet {
                damping_pct: -1.0,
                ..UncertaintySet::default()
            },
            UncertaintySet {
                delay_samples: MAX_SWEEP_DELAY_SAMPLES + 1,
                ..UncertaintySet::default()
            },
        ] {
            assert!(set.check().is_err(), "{set:?}");
        }
        assert!(UncertaintySet::default().check().is_ok());
    }
}
