//! Everything `imcctl design` and `imcd --check-config` report about a design, as one serialisable value with a text
//! rendering: the models (and the reductions of the full plant with their errors), Q, Q_D,
//! noise amplification, the validation report and the simulated figures.

use std::fmt;

use num_complex::Complex64;
use serde::Serialize;

use super::models;
use super::simulate::{simulate, Scenario, SimFigures};
use super::validate::{validate, z_num, Report};
use super::{Design, DesignError, DesignSpec};
use crate::lti::{pade_reduce, routh_reduce, Tf};

/// A transfer function as a control engineer reads it.
#[derive(Clone, Debug, Serialize)]
pub struct TfSummary {
    /// Numerator, descending powers of s.
    pub num: Vec<f64>,
    /// Denominator, descending powers of s.
    pub den: Vec<f64>,
    /// DC gain (None: pole at s = 0).
    pub dc_gain: Option<f64>,
    /// Poles as [re, im].
    pub poles: Vec<[f64; 2]>,
    /// Zeros as [re, im].
    pub zeros: Vec<[f64; 2]>,
}

impl TfSummary {
    /// Summarises `g` (the denominator made monic).
    pub fn new(g: &Tf) -> TfSummary {
        let g = g.normalize();
        let c = |v: Vec<Complex64>| v.into_iter().map(|p| [p.re, p.im]).collect();
        TfSummary {
            num: g.num().descending(),
            den: g.den().descending(),
            dc_gain: g.dc_gain(),
            poles: c(g.poles()),
            zeros: c(g.zeros()),
        }
    }
}

/// A reduction of the full plant, with how far it is from it.
#[derive(Clone, Debug, Serialize)]
pub struct Reduction {
    /// "routh" or "pade".
    pub method: &'static str,
    /// The reduced model (None when the reduction failed; see `error`).
    pub model: Option<TfSummary>,
    /// Whether the reduced model is stable.
    pub stable: Option<bool>,
    /// max_w |G(jw) - G_r(jw)| / max_w |G(jw)|, over 1e-3..1e2 rad/s.
    pub relative_freq_error: Option<f64>,
    /// Why the reduction failed.
    pub error: Option<String>,
}

/// The full design report.
#[derive(Clone, Debug, Serialize)]
pub struct DesignReport {
    /// The request.
    pub spec: DesignSpec,
    /// The model in the loop.
    pub plant: TfSummary,
    /// Routh and Pade reductions of the full plant to `spec.order`.
    pub reductions: Vec<Reduction>,
    /// The internal model.
    pub model: TfSummary,
    /// Q(s).
    pub q: TfSummary,
    /// Q_D(s), 2-DOF only.
    pub qd: Option<TfSummary>,
    /// The poles Q_D cancels, [re, im].
    pub qd_cancelled_poles: Vec<[f64; 2]>,
    /// max_w |Q Q_D(jw)| / |Q Q_D(0)|.
    pub noise_amplification: f64,
    /// Closed loop with the plant: poles, verdict, margins.
    pub validation: Report,
    /// The scenario simulated.
    pub scenario: Scenario,
    /// Figures of the simulated scenario.
    pub simulation: SimFigures,
}

fn reduction(method: &'static str, k: usize) -> Reduction {
    let full = models::full();
    let r = match method {
        "routh" => routh_reduce(&full, k),
        _ => pade_reduce(&full, k),
    };
    match r {
        Ok(g) => Reduction {
            method,
            stable: Some(g.is_stable()),
            relative_freq_error: Some(relative_freq_error(&full, &g)),
            model: Some(TfSummary::new(&g)),
            error: None,
        },
        Err(e) => Reduction {
            method,
            model: None,
            stable: None,
            relative_freq_error: None,
            error: Some(e.to_string()),
        },
    }
}

/// max_w |G - G_r| / max_w |G| on a log grid of 1e-3..1e2 rad/s, 100 points a decade.
pub fn relative_freq_error(g: &Tf, gr: &Tf) -> f64 {
    let (mut num, mut den) = (0.0_f64, 0.0_f64);
    for k in 0..=500 {
        let w = 10f64.powf(-3.0 + k as f64 / 100.0);
        let a = g.freq_response(w);
        num = num.max((a - gr.freq_response(w)).norm());
        den = den.max(a.norm());
    }
    num / den
}

impl DesignReport {
    /// Builds the report, simulating `scenario`.
    pub fn new(design: &Design, scenario: &Scenario) -> Result<DesignReport, DesignError> {
        let (_, simulation) = simulate(design, scenario)?;
        Ok(DesignReport {
            spec: design.spec.clone(),
            plant: TfSummary::new(&design.plant),
            reductions: vec![
                reduction("routh", design.spec.order),
                reduction("pade", design.spec.order),
            ],
            model: TfSummary::new(&design.model),
            q: TfSummary::new(&design.q),
            qd: design.qd.as_ref().map(|d| TfSummary::new(&d.qd)),
            qd_cancelled_poles: design.qd.as_ref().map_or(Vec::new(), |d| {
                d.poles.iter().map(|p| [p.re, p.im]).collect()
            }),
            noise_amplification: design.noise_amplification,
            validation: validate(design),
            scenario: scenario.clone(),
            simulation,
        })
    }
}

fn poly(c: &[f64]) -> String {
    let n = c.len();
    let mut s = String::new();
    for (i, a) in c.iter().enumerate().filter(|(_, a)| **a != 0.0) {
        let var = match n - 1 - i {
            0 => String::new(),
            1 => " s".into(),
            p => format!(" s^{p}"),
        };
        let sign = match (s.is_empty(), *a < 0.0) {
            (true, true) => "-",
            (true, false) => "",
            (false, true) => " - ",
            (false, false) => " + ",
        };
        s.push_str(&format!("{sign}{:.6}{var}", a.abs()));
    }
    if s.is_empty() {
        "0".into()
    } else {
        s
    }
}

fn tf_line(t: &TfSummary) -> String {
    format!("({}) / ({})", poly(&t.num), poly(&t.den))
}

fn pole_list(p: &[[f64; 2]]) -> String {
    p.iter()
        .map(|[re, im]| {
            if im.abs() < 1e-12 {
                format!("{re:.4}")
            } else {
                format!("{re:.4}{im:+.4}j")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

impl fmt::Display for DesignReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.spec;
        writeln!(
            f,
            "== design: {} {}, internal model {}, plant in the loop {}",
            s.structure,
            if s.structure == crate::imc::Structure::TwoDof {
                format!("(Q_D rule {}, cancel {})", s.qd_rule, s.cancel)
            } else {
                String::new()
            },
            s.model,
            s.plant_label()
        )?;
        writeln!(
            f,
            "   lambda = {} s, lambda_d = {} s, rate = {} Hz",
            s.lambda, s.lambda_d, s.rate_hz
        )?;
        writeln!(f, "plant G(s)      = {}", tf_line(&self.plant))?;
        writeln!(
            f,
            "   DC gain {:.4}; poles {}",
            self.plant.dc_gain.unwrap_or(f64::NAN),
            pole_list(&self.plant.poles)
        )?;
        for r in &self.reductions {
            match (&r.model, &r.error) {
                (Some(m), _) => writeln!(
                    f,
                    "{:<5} order {}   = {}\n   DC gain {:.4}; poles {}; {}; relative frequency-response error {:.3}",
                    r.method,
                    s.order,
                    tf_line(m),
                    m.dc_gain.unwrap_or(f64::NAN),
                    pole_list(&m.poles),
                    if r.stable == Some(true) { "stable" } else { "UNSTABLE" },
                    r.relative_freq_error.unwrap_or(f64::NAN)
                )?,
                (None, Some(e)) => writeln!(f, "{:<5} order {}: failed: {e}", r.method, s.order)?,
                _ => {}
            }
        }
        writeln!(f, "model G_m(s)    = {}", tf_line(&self.model))?;
        writeln!(
            f,
            "   DC gain {:.4}; poles {}",
            self.model.dc_gain.unwrap_or(f64::NAN),
            pole_list(&self.model.poles)
        )?;
        writeln!(f, "Q(s)            = {}", tf_line(&self.q))?;
        if let Some(qd) = &self.qd {
            writeln!(f, "Q_D(s)          = {}", tf_line(qd))?;
            writeln!(
                f,
                "   cancels the model poles {}",
                pole_list(&self.qd_cancelled_poles)
            )?;
        }
        let v = &self.validation;
        writeln!(
            f,
            "noise amplification max|Q Q_D(jw)|/|Q Q_D(0)| = {:.3} ({})",
            self.noise_amplification,
            if v.noise_ok {
                "below 20"
            } else {
                "ABOVE the thesis's limit of 20"
            }
        )?;
        writeln!(
            f,
            "   absolute: max|Q Q_D(jw)| = {:.3} plant units of command per m/s of speed noise",
            v.noise_gain_peak
        )?;
        writeln!(f, "== validation: {}", v.verdict)?;
        if let Some(d) = &v.discrete {
            writeln!(
                f,
                "   discrete loop at {} Hz: spectral radius {} with a {}-sample delay, {} with none ({})",
                d.rate_hz,
                z_num(d.spectral_radius),
                d.delay_samples,
                z_num(d.spectral_radius_no_delay),
                if d.stable { "below 1: stable" } else { "NOT below 1: UNSTABLE" }
            )?;
        }
        let cl: Vec<[f64; 2]> = v.closed_loop_poles.iter().map(|p| [p.re, p.im]).collect();
        writeln!(
            f,
            "   continuous-time closed-loop poles ({}): {}",
            if v.continuous_stable {
                "stable"
            } else {
                "UNSTABLE"
            },
            pole_list(&cl)
        )?;
        if let Some(p) = &v.slowest_load_pole {
            writeln!(f, "   slowest mode a load disturbance excites: {:.4}{:+.4}j (time constant {:.1} s, damping {:.3})", p.re, p.im.abs(), p.time_constant_s, p.damping)?;
        }
        let m = &v.margins;
        let opt =
            |x: Option<f64>, unit: &str| x.map_or("none".to_string(), |x| format!("{x:.2} {unit}"));
        if v.stable {
            writeln!(
                f,
                "   phase margin {} at {}; gain margin {} at {}; lower gain margin {} at {}",
                opt(m.phase_margin_deg, "deg"),
                opt(m.gain_crossover_rad_s, "rad/s"),
                opt(m.gain_margin_db, "dB"),
                opt(m.phase_crossover_rad_s, "rad/s"),
                opt(m.lower_gain_margin_db, "dB"),
                opt(m.lower_phase_crossover_rad_s, "rad/s")
            )?;
        } else {
            writeln!(
                f,
                "   (stability margins are not meaningful for an unstable loop)"
            )?;
        }
        for w in &v.warnings {
            writeln!(f, "   WARNING: {w}")?;
        }
        let sim = &self.simulation;
        let sc = &self.scenario;
        writeln!(
            f,
            "== simulation: set-point step {} m/s, {:?} disturbance {} at {} s, {} s at {} Hz",
            sc.setpoint,
            sc.disturbance,
            sc.disturbance_size,
            sc.disturbance_time_s,
            sc.duration_s,
            s.rate_hz
        )?;
        let t =
            |x: Option<f64>| x.map_or("not within the run".to_string(), |x| format!("{x:.2} s"));
        if let Some(td) = sim.diverged_at_s {
            writeln!(f, "   DIVERGED at t = {td:.2} s (|y| beyond 1e6 m/s): the loop is unstable with this plant")?;
        } else {
            writeln!(
                f,
                "   IAE {:.4} m, ISE {:.4}; overshoot {:.2} %, settling {}",
                sim.iae,
                sim.ise,
                sim.overshoot_pct,
                t(sim.settling_time_s)
            )?;
            writeln!(
                f,
                "   disturbance: peak deviation {:.4} m/s, recovery {}; peak |u| {:.3}",
                sim.disturbance_peak_mps,
                t(sim.recovery_time_s),
                sim.u_peak
            )?;
        }
        Ok(())
    }
}
