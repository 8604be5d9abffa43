//! The truth about a design with the plant in the loop: closed-loop poles, a stable/unstable
//! verdict, gain and phase margins, noise amplification and which modes a load disturbance
//! excites. Printed by `imcctl design` and `imcd --check-config`; machine-readable as JSON.
//!
//! The verdict is the discrete loop's as the daemon runs it ([`super::discrete_loop`]) as well
//! as the continuous one's: a design passes only when both are stable. [`Report::refusal`]
//! turns the report into the accept/refuse decision `imcd` and `imcctl design` share.

use num_complex::Complex64;
use serde::Serialize;

use super::closed_loop::{loop_gain, ClosedLoop};
use super::design::Design;
use super::discrete_loop::{self, DiscreteCheck};
use super::noise::NOISE_LIMIT;

/// One pole, described for a control engineer.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Pole {
    /// Real part, 1/s.
    pub re: f64,
    /// Imaginary part, rad/s.
    pub im: f64,
    /// Damping ratio -re/|p| (1 for a real pole; negative when unstable).
    pub damping: f64,
    /// Decay time constant -1/re, s (negative when unstable).
    pub time_constant_s: f64,
}

impl Pole {
    fn new(p: Complex64) -> Pole {
        Pole {
            re: p.re,
            im: p.im,
            damping: if p.norm() > 0.0 {
                -p.re / p.norm()
            } else {
                1.0
            },
            time_constant_s: -1.0 / p.re,
        }
    }
}

/// Stability margins of the loop L = C G, C = Q Q_D / (1 - Q Q_D G_m).
///
/// IMC loops have integral action, so |L| is large at low frequency and the phase can cross
/// -180 deg there too: such a crossing bounds how far the gain may *fall* (a lower gain
/// margin), while a crossing with |L| < 1 bounds how far it may rise (the usual one).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Margins {
    /// Smallest upper gain margin over the phase crossovers with |L| < 1, dB (None: none).
    pub gain_margin_db: Option<f64>,
    /// Where it is, rad/s.
    pub phase_crossover_rad_s: Option<f64>,
    /// Smallest lower gain margin over the phase crossovers with |L| > 1, dB (None: none).
    pub lower_gain_margin_db: Option<f64>,
    /// Where it is, rad/s.
    pub lower_phase_crossover_rad_s: Option<f64>,
    /// Smallest phase margin over the gain crossovers, degrees (None: |L| never crosses 1).
    pub phase_margin_deg: Option<f64>,
    /// Where it is, rad/s.
    pub gain_crossover_rad_s: Option<f64>,
}

/// The validation report.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// True when the loop is stable both as the daemon runs it (discrete) and in continuous
    /// time: what decides whether the design may run.
    pub stable: bool,
    /// True when every continuous-time closed-loop pole has a negative real part.
    pub continuous_stable: bool,
    /// The discrete loop the daemon runs (None: it cannot be formed; see the verdict).
    pub discrete: Option<DiscreteCheck>,
    /// One line for humans.
    pub verdict: String,
    /// All continuous-time closed-loop poles (roots of the characteristic polynomial), slowest first.
    pub closed_loop_poles: Vec<Pole>,
    /// Poles that a load (input) disturbance excites: the poles of y/d_in after cancellation.
    pub load_response_poles: Vec<Pole>,
    /// The slowest pole in the load response.
    pub slowest_load_pole: Option<Pole>,
    /// Stability margins (meaningful only for a stable loop).
    pub margins: Margins,
    /// max_w |Q Q_D(jw)| / |Q Q_D(0)|.
    pub noise_amplification: f64,
    /// max_w |Q Q_D(jw)|: command (plant units) per m/s of speed-sensor noise.
    pub noise_gain_peak: f64,
    /// Whether the (relative) noise amplification is below the thesis's limit of 20. Tustin maps
    /// the whole jw axis onto the unit circle, so the discrete controller's figure is the same.
    pub noise_ok: bool,
    /// Things a user should know before deploying.
    pub warnings: Vec<String>,
}

/// Relative tolerance for matching a pole with a zero of the same response.
const CANCEL_TOL: f64 = 1e-5;

/// Validates `design` with its plant in the loop.
pub fn validate(design: &Design) -> Report {
    let cl = ClosedLoop::new(design);
    let mut poles: Vec<Complex64> = cl.poles();
    sort_slowest_first(&mut poles);
    let continuous_stable = poles.iter().all(|p| p.re < 0.0);
    let discrete = discrete_loop::check(design);
    let discrete_stable = discrete.as_ref().is_ok_and(|d| d.stable);
    let stable = continuous_stable && discrete_stable;
    let mut load: Vec<Complex64> = cl.din_to_y.minreal(CANCEL_TOL).poles();
    sort_slowest_first(&mut load);
    let margins = margins(design);
    let noise_ok = design.noise_amplification < NOISE_LIMIT;

    let mut warnings = Vec::new();
    let plant = design.spec.plant_label();
    let how = |d: &DiscreteCheck| {
        format!(
            "as the daemon runs it (Tustin controller at {} Hz, ZOH plant, {}-sample delay): discrete spectral radius {}, {} pole z = {} {} {}j (|z| {}, s = {:.4}{:+.4}j 1/s)",
            d.rate_hz,
            d.delay_samples,
            z_num(d.spectral_radius),
            if d.stable { "slowest" } else { "most critical" },
            z_num(d.critical_pole.re),
            if d.critical_pole.im < 0.0 { '-' } else { '+' },
            z_num(d.critical_pole.im.abs()),
            z_num(d.critical_pole.magnitude),
            d.critical_pole.s_re,
            d.critical_pole.s_im
        )
    };
    let verdict = match (&discrete, continuous_stable) {
        (Err(e), _) => format!(
            "UNSTABLE with the {plant} plant in the loop: the discrete loop the daemon runs cannot be formed ({e}); do not deploy"
        ),
        (Ok(d), _) if !d.stable => {
            let no_delay = if d.spectral_radius_no_delay >= 1.0 {
                format!(" (with no delay: {})", z_num(d.spectral_radius_no_delay))
            } else {
                String::new()
            };
            format!(
                "UNSTABLE with the {plant} plant in the loop {}{no_delay}; do not deploy",
                how(d)
            )
        }
        (Ok(_), false) => {
            let worst = poles
                .iter()
                .copied()
                .fold(Complex64::new(f64::NEG_INFINITY, 0.0), |a, b| {
                    if b.re > a.re {
                        b
                    } else {
                        a
                    }
                });
            format!(
                "UNSTABLE with the {plant} plant in the loop: closed-loop pole at {:.4}{:+.4}j 1/s; do not deploy",
                worst.re,
                worst.im.abs()
            )
        }
        (Ok(d), true) => format!(
            "STABLE with the {plant} plant in the loop {} (continuous time: slowest closed-loop pole Re = {:.4} 1/s)",
            how(d),
            poles.first().map_or(f64::NAN, |p| p.re)
        ),
    };
    if !noise_ok {
        warnings.push(format!(
            "noise amplification {:.2} exceeds the thesis's limit of {NOISE_LIMIT}",
            design.noise_amplification
        ));
    }
    if let Some(p) = load.first() {
        if p.re < 0.0 && -1.0 / p.re > 60.0 {
            warnings.push(format!(
                "a load disturbance excites a mode with time constant {:.0} s (pole {:.4}{:+.4}j): it rings for minutes; consider 2-DOF with cancel = slowest",
                -1.0 / p.re,
                p.re,
                p.im.abs()
            ));
        }
    }
    let mismatch_dc = design.plant.dc_gain().zip(design.model.dc_gain());
    if let Some((gp, gm)) = mismatch_dc {
        let ratio = gp / gm;
        if !(0.5..=2.0).contains(&ratio) {
            warnings.push(format!(
                "the internal model's DC gain ({gm:.4}) is {ratio:.1}x off the plant's ({gp:.4}): the loop gain is that much off the design"
            ));
        }
    }
    Report {
        stable,
        continuous_stable,
        discrete: discrete.ok(),
        verdict,
        closed_loop_poles: poles.into_iter().map(Pole::new).collect(),
        slowest_load_pole: load.first().copied().map(Pole::new),
        load_response_poles: load.into_iter().map(Pole::new).collect(),
        margins,
        noise_amplification: design.noise_amplification,
        noise_gain_peak: design.noise_gain_peak,
        noise_ok,
        warnings,
    }
}

/// A z-plane figure: six decimals near the unit circle, where they matter, and scientific
/// notation for the absurd ones.
pub fn z_num(x: f64) -> String {
    if x.abs() < 1e4 {
        format!("{x:.6}")
    } else {
        format!("{x:.4e}")
    }
}

/// What a run of a design may accept that validation would otherwise refuse.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Allow {
    /// Run an unstable design (bench experiments only).
    pub unstable: bool,
    /// Run a design whose noise amplification is above the thesis's limit of 20.
    pub high_noise: bool,
}

impl Report {
    /// Why the design must not run, given what is allowed (None: it may run).
    pub fn refusal(&self, allow: Allow) -> Option<String> {
        if !self.stable && !allow.unstable {
            return Some(self.verdict.clone());
        }
        if !self.noise_ok && !allow.high_noise {
            return Some(format!(
                "noise amplification max|Q Q_D(jw)|/|Q Q_D(0)| = {:.3} is above the thesis's limit of {NOISE_LIMIT} (absolute peak {:.3} plant units per m/s of speed noise)",
                self.noise_amplification, self.noise_gain_peak
            ));
        }
        None
    }
}

fn sort_slowest_first(p: &mut [Complex64]) {
    p.sort_by(|a, b| b.re.total_cmp(&a.re).then(a.im.total_cmp(&b.im)));
}

/// Gain and phase margins from a log-frequency sweep with bisection at each crossing.
pub fn margins(design: &Design) -> Margins {
    margins_of(&|w| loop_gain(design, w))
}

/// The margins of any loop transfer function given pointwise, `l(w) = L(jw)` (e.g. with a
/// transport delay's e^{-jw theta}, which no polynomial holds), on 1e-4..1e4 rad/s.
pub fn margins_of(l: &dyn Fn(f64) -> Complex64) -> Margins {
    let per_decade = 60;
    let (lo, hi) = (-4.0_f64, 4.0_f64);
    let n = ((hi - lo) * per_decade as f64) as usize;
    let grid: Vec<f64> = (0..=n)
        .map(|k| 10f64.powf(lo + k as f64 / per_decade as f64))
        .collect();
    let mut gm: Option<(f64, f64)> = None;
    let mut lower: Option<(f64, f64)> = None;
    let mut pm: Option<(f64, f64)> = None;
    let bisect = |mut a: f64, mut b: f64, f: &dyn Fn(f64) -> f64| {
        let fa0 = f(a);
        if fa0 == 0.0 {
            return a;
        }
        for _ in 0..80 {
            let m = (a * b).sqrt();
            if (f(m) > 0.0) == (fa0 > 0.0) {
                a = m;
            } else {
                b = m;
            }
        }
        (a * b).sqrt()
    };
    for win in grid.windows(2) {
        let (a, b) = (win[0], win[1]);
        let (la, lb) = (l(a), l(b));
        if !(la.is_finite() && lb.is_finite()) {
            continue;
        }
        // Gain crossover: |L| = 1.
        if (la.norm() - 1.0).signum() != (lb.norm() - 1.0).signum() {
            let w = bisect(a, b, &|w| l(w).norm() - 1.0);
            let margin = 180.0 + l(w).arg().to_degrees();
            let margin = if margin > 180.0 {
                margin - 360.0
            } else {
                margin
            };
            if pm.is_none_or(|(m, _)| margin < m) {
                pm = Some((margin, w));
            }
        }
        // Phase crossover: Im L changes sign while Re L < 0.
        if la.im.signum() != lb.im.signum() && la.re < 0.0 && lb.re < 0.0 {
            let w = bisect(a, b, &|w| l(w).im);
            let margin = -20.0 * l(w).norm().log10();
            let slot = if margin >= 0.0 { &mut gm } else { &mut lower };
            if slot.is_none_or(|(m, _)| margin.abs() < m) {
                *slot = Some((margin.abs(), w));
            }
        }
    }
    Margins {
        gain_margin_db: gm.map(|g| g.0),
        phase_crossover_rad_s: gm.map(|g| g.1),
        lower_gain_margin_db: lower.map(|g| g.0),
        lower_phase_crossover_rad_s: lower.map(|g| g.1),
        phase_margin_deg: pm.map(|p| p.0),
        gain_crossover_rad_s: pm.map(|p| p.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imc::spec::{Cancel, DesignSpec, ModelChoice, Preset, QdRule, Structure};

    #[test]
    fn thesis_2dof_is_unstable_on_the_full_plant_and_says_so() {
        let r = validate(&Design::new(&Preset::Thesis2dof.spec()).unwrap());
        assert!(!r.stable);
        assert!(r.verdict.starts_with("UNSTABLE"));
        assert!(r.closed_loop_poles[0].re > 0.0);
    }

    #[test]
    fn the_same_design_is_stable_on_its_own_model() {
        // On the listing model itself the loop is nominal: its poles are those of the model,
        // of Q and of Q_D, all stable.
        let spec = DesignSpec {
            plant: ModelChoice::Listing,
            ..Preset::Thesis2dof.spec()
        };
        assert!(validate(&Design::new(&spec).unwrap()).stable);
    }

    #[test]
    fn one_dof_with_a_perfect_model_rings_and_2dof_cancels_the_ring() {
        let base = DesignSpec {
            plant: ModelChoice::Full,
            model: ModelChoice::Full,
            lambda: 1.0,
            lambda_d: 0.8,
            qd_rule: QdRule::Eq32,
            cancel: Cancel::Slowest,
            ..Preset::Recommended.spec()
        };
        let one = validate(
            &Design::new(&DesignSpec {
                structure: Structure::OneDof,
                ..base.clone()
            })
            .unwrap(),
        );
        let two = validate(
            &Design::new(&DesignSpec {
                structure: Structure::TwoDof,
                ..base
            })
            .unwrap(),
        );
        // 1-DOF: the load response keeps eq 4.9's pair at -0.0037 +/- 0.2468j.
        let p1 = one.slowest_load_pole.unwrap();
        assert!(
            (p1.re + 0.0037041).abs() < 1e-4 && (p1.im.abs() - 0.24677).abs() < 1e-4,
            "{p1:?}"
        );
        assert!(!one.warnings.is_empty());
        // 2-DOF: the pair is gone from the load response.
        let p2 = two.slowest_load_pole.unwrap();
        assert!(p2.re < -0.05, "{p2:?}");
        assert!(one.stable && two.stable);
    }

    #[test]
    fn margins_of_a_known_loop() {
        // Nominal 1-DOF with a first-order model G = 1/(s+1), lambda = 1: C = Q/(1 - G Q) =
        // (s+1)/(lambda s), L = C G = 1/(lambda s): phase margin 90 deg at w = 1/lambda, no
        // phase crossover.
        let d = crate::imc::one_dof::first_order_design(
            1.0,
            1.0,
            DesignSpec {
                lambda: 1.0,
                ..Preset::Thesis1dof.spec()
            },
        );
        let m = margins(&d);
        assert!((m.phase_margin_deg.unwrap() - 90.0).abs() < 1e-6);
        assert!((m.gain_crossover_rad_s.unwrap() - 1.0).abs() < 1e-6);
        assert!(m.gain_margin_db.is_none() && m.lower_gain_margin_db.is_none());
    }
}
