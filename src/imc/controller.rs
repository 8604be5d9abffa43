//! The run-time discrete 2-DOF IMC controller.
//!
//! Q, Q_D and the internal model G_m are discretised by Tustin at the loop period (in
//! state-space form). Tustin
//! gives every one of them a direct feed-through (b0 != 0), so the internal model's output at
//! step k depends on the command u(k) being computed: an algebraic loop. Each filter's output
//! is split into a free part (from past state) plus b0 times its input, and the loop is solved
//! in closed form, so there is no one-sample delay:
//!
//! ```text
//! u = q_free + q0 (r - qd_free - qd0 (y - m_free - m0 u))
//! u = [q_free + q0 (r - qd_free - qd0 (y - m_free))] / (1 - q0 qd0 m0)
//! ```
//!
//! The step is split in two: [`Controller::compute`] returns the command it wants, and
//! [`Controller::commit`] advances the states with the command that was actually applied
//! (after the safety envelope's clamps, rate limits and traction control). The internal model
//! therefore always sees the real actuator input, its disturbance estimate y - y_m stays the
//! true one under saturation, and nothing winds up.
//!
//! That alone ([`AntiWindup::Model`]) leaves Q and Q_D running as if their command had gone
//! out: with a perfect model the loop never sees what the saturation took away, and that
//! deficit decays at the plant's own pace. [`AntiWindup::Conditioned`] (Hanus) also advances
//! Q with the input e_r that would have produced the applied command, q_free + q0 e_r =
//! u_applied, so Q's state describes what the plant was given and the loop resumes from there
//! with the designed dynamics. Q_D needs no conditioning: its input is the disturbance
//! estimate, already formed with the applied command.
//!
//! All signals are deviations from the engagement point (speed in m/s, effort in plant
//! units); [`Controller::reset`] zeroes every state, so engaging is bumpless.

use super::design::Design;
use super::spec::AntiWindup;
use super::DesignError;
use crate::lti::{c2d_tustin_ss, DiscreteSsState, Ss, Tf};

/// The discrete controller. Allocates nothing after construction.
#[derive(Clone, Debug)]
pub struct Controller {
    q: DiscreteSsState,
    qd: Option<DiscreteSsState>,
    model: DiscreteSsState,
    /// 1 / (1 - q0 qd0 m0), fixed at construction.
    inv_kappa: f64,
    /// Whether Q is conditioned on the applied command.
    conditioned: bool,
    /// (r, y, u computed) of the step awaiting its commit.
    pending: Option<(f64, f64, f64)>,
}

/// What the controller computed in one step (for telemetry and tests).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepTrace {
    /// The internal model's output y_m, m/s.
    pub model_output: f64,
    /// The disturbance estimate y - y_m, m/s.
    pub disturbance_estimate: f64,
}

/// Tustin in state-space form: the z^-1 coefficients of a fourth-order filter with poles near
/// z = 1 (eq 4.9 at 100 Hz) lose about ten digits to rounding, the state-space form does not.
fn tustin(g: &Tf, ts: f64) -> Result<DiscreteSsState, DesignError> {
    Ok(c2d_tustin_ss(&Ss::from_tf(g)?, ts)?.state()?)
}

impl Controller {
    /// Discretises the design at its own rate.
    pub fn new(design: &Design) -> Result<Controller, DesignError> {
        let ts = design.period_s();
        let q = tustin(&design.q, ts)?;
        let qd = match &design.qd {
            Some(d) => Some(tustin(&d.qd, ts)?),
            None => None,
        };
        let model = tustin(&design.model, ts)?;
        let qd0 = qd.as_ref().map_or(1.0, |f| f.feedthrough());
        let kappa = 1.0 - q.feedthrough() * qd0 * model.feedthrough();
        if kappa.abs() <= 1e-12 || !kappa.is_finite() {
            return Err(DesignError::Parameter(
                "the discretised loop is ill-posed (1 - q0 qd0 m0 = 0): change lambda or the rate"
                    .into(),
            ));
        }
        // Tustin gives Q a non-zero feed-through q0, which conditioning divides by.
        let conditioned =
            design.spec.anti_windup == AntiWindup::Conditioned && q.feedthrough().abs() > 1e-300;
        Ok(Controller {
            q,
            qd,
            model,
            inv_kappa: 1.0 / kappa,
            conditioned,
            pending: None,
        })
    }

    /// Zeroes every state: the controller is at rest at the current operating point.
    pub fn reset(&mut self) {
        self.q.reset();
        if let Some(f) = &mut self.qd {
            f.reset();
        }
        self.model.reset();
        self.pending = None;
    }

    /// The command for set point `r` and measurement `y` (deviations, m/s), in plant units.
    /// Call [`commit`](Self::commit) with the command actually applied before the next step.
    pub fn compute(&mut self, r: f64, y: f64) -> f64 {
        let (m_free, m0) = (self.model.free_output(), self.model.feedthrough());
        let (qd_free, qd0) = self
            .qd
            .as_ref()
            .map_or((0.0, 1.0), |f| (f.free_output(), f.feedthrough()));
        let (q_free, q0) = (self.q.free_output(), self.q.feedthrough());
        let u = (q_free + q0 * (r - qd_free - qd0 * (y - m_free))) * self.inv_kappa;
        self.pending = Some((r, y, u));
        // Rounding aside, the solved u satisfies the loop equations exactly. The rounding is
        // relative to the largest term (a very fast Q's terms are huge and cancel), and a loop
        // that has diverged to inf or NaN has nothing left to check.
        debug_assert!({
            let dhat = y - (m_free + m0 * u);
            let e = r - (qd_free + qd0 * dhat);
            let scale = 1.0 + u.abs() + q_free.abs() + (q0 * e).abs();
            !scale.is_finite() || ((q_free + q0 * e) - u).abs() <= 1e-9 * scale
        });
        u
    }

    /// Advances every state with the command that was applied (plant units). Returns what the
    /// step computed. Without a preceding [`compute`](Self::compute) it does nothing.
    pub fn commit(&mut self, u_applied: f64) -> Option<StepTrace> {
        let (r, y, u) = self.pending.take()?;
        let y_m = self.model.commit(u_applied);
        let dhat = y - y_m;
        let qd_out = match &mut self.qd {
            Some(f) => f.commit(dhat),
            None => dhat,
        };
        // Conditioning (Hanus): the input e_r with q_free + q0 e_r = u_applied, the realisable
        // one. When the command was applied as computed, e_r is r - qd_out up to rounding;
        // the plain input is kept then, so the two options are the same to the bit.
        let e = if self.conditioned && u_applied != u {
            (u_applied - self.q.free_output()) / self.q.feedthrough()
        } else {
            r - qd_out
        };
        self.q.commit(e);
        Some(StepTrace {
            model_output: y_m,
            disturbance_estimate: dhat,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imc::filter::imc_filter;
    use crate::imc::spec::{Cancel, DesignSpec, ModelChoice, Preset, QdRule, Structure};
    use crate::lti::c2d_tustin;

    fn spec(plant: ModelChoice, model: ModelChoice, structure: Structure) -> DesignSpec {
        DesignSpec {
            plant,
            model,
            structure,
            lambda: 0.9,
            lambda_d: 0.5,
            qd_rule: QdRule::Eq32,
            cancel: Cancel::All,
            qd_order: None,
            ..Preset::Recommended.spec()
        }
    }

    /// Runs the controller against the Tustin discretisation of its own model: Tustin is a
    /// substitution, so the discrete loop then obeys the nominal identity y/r = F exactly.
    #[test]
    fn nominal_discrete_loop_tracks_through_the_tustin_filter_exactly() {
        for st in [Structure::OneDof, Structure::TwoDof] {
            let d = Design::new(&spec(ModelChoice::Listing, ModelChoice::Listing, st)).unwrap();
            let mut c = Controller::new(&d).unwrap();
            let mut plant = c2d_tustin(&d.model, d.period_s()).unwrap().state();
            let mut f = c2d_tustin(&imc_filter(0.9, 1), d.period_s())
                .unwrap()
                .state();
            // The Tustin plant has feed-through: solve y = p_free + p0 u with the controller's
            // u by fixed-point (the loop is contractive here) and compare with F's response.
            for _ in 0..500 {
                let want = f.step(1.0);
                let mut u = 0.0;
                let mut y = plant.free_output();
                for _ in 0..200 {
                    let mut probe = c.clone();
                    u = probe.compute(1.0, y);
                    y = plant.output_given(u);
                }
                c.compute(1.0, y);
                let tr = c.commit(u).unwrap();
                plant.commit(u);
                assert!((y - want).abs() < 1e-9, "{st:?}: y {y} F {want}");
                assert!(tr.disturbance_estimate.abs() < 1e-9);
            }
        }
    }

    #[test]
    fn first_order_closed_forms() {
        // Listing model in the loop with itself, 1-DOF: F = 1/(lambda s + 1) is first order, so
        // the set-point response is 1 - exp(-t/lambda) and an output disturbance decays as
        // exp(-(t - t_d)/lambda). The sim's plant is ZOH-exact, the controller Tustin: the
        // difference is the discretisation error, O(T) at 1 kHz.
        use crate::imc::simulate::{simulate, DisturbanceKind, Scenario};
        let d = Design::new(&DesignSpec {
            rate_hz: 1000.0,
            ..spec(
                ModelChoice::Listing,
                ModelChoice::Listing,
                Structure::OneDof,
            )
        })
        .unwrap();
        let sc = Scenario {
            duration_s: 20.0,
            disturbance: DisturbanceKind::Output,
            disturbance_time_s: 10.0,
            ..Scenario::default()
        };
        let (o, _) = simulate(&d, &sc).unwrap();
        for k in 0..o.t.len() {
            let t = o.t[k];
            let want = if t < 10.0 {
                1.0 - (-t / 0.9).exp()
            } else {
                1.0 - (-t / 0.9).exp() + (-(t - 10.0) / 0.9).exp()
            };
            assert!((o.y[k] - want).abs() < 2e-3, "t {t}: {} vs {want}", o.y[k]);
        }
    }

    #[test]
    fn saturation_does_not_wind_up_the_internal_model() {
        // Plant = model (Tustin), command clamped hard: the model is fed the applied command,
        // so the disturbance estimate stays exactly zero and there is nothing to wind up.
        let d = Design::new(&spec(
            ModelChoice::Full,
            ModelChoice::Full,
            Structure::TwoDof,
        ))
        .unwrap();
        let mut c = Controller::new(&d).unwrap();
        let mut plant = tustin(&d.model, d.period_s()).unwrap();
        for _ in 0..3000 {
            // With the clamp active the applied u is the clamp value, so the Tustin plant's
            // output (which feeds through u) is known before compute.
            let u = 0.05;
            let y = plant.output_given(u);
            let want = c.compute(1.0, y);
            assert!(want > u, "the clamp must be active for this test");
            let tr = c.commit(u).unwrap();
            plant.commit(u);
            assert!(
                tr.disturbance_estimate.abs() < 1e-9,
                "{}",
                tr.disturbance_estimate
            );
        }
    }

    /// 1-DOF IMC of G = G_m = 1/(tau s + 1) at 1 kHz with the given anti-windup.
    fn first_order(tau: f64, lambda: f64, anti_windup: AntiWindup) -> Design {
        let spec = DesignSpec {
            structure: Structure::OneDof,
            lambda,
            rate_hz: 1000.0,
            anti_windup,
            ..Preset::Thesis1dof.spec()
        };
        crate::imc::one_dof::first_order_design(1.0, tau, spec)
    }

    #[test]
    fn conditioning_restarts_the_reference_from_the_plant_as_the_closed_form_says() {
        // G = G_m = 1/(tau s + 1), Q = (tau s + 1)/(lambda s + 1) = tau/lambda + (1 -
        // tau/lambda) x with x = e/(lambda s + 1); tau = 5, lambda = 0.5, a unit set-point
        // step, the command clamped at 2. Conditioned: Q is driven by the e_r with
        // Q's output = u_applied, which makes x' = (u_applied - x)/tau: x is the model's
        // output. So y = 2 (1 - e^{-t/tau}) while u = 10 - 9 x > 2, i.e. until
        // t1 = tau ln(9/5), then y = 1 - (1/9) e^{-(t - t1)/lambda}. With the model
        // anti-windup x = 1 - e^{-t/lambda} runs on regardless, the command leaves the clamp
        // at ln(9)/2 s with the plant behind it, and the plant closes the gap at its own
        // pace, tau: at 10 s it is still more than 5 % short.
        use crate::imc::simulate::{simulate, DisturbanceKind, Scenario};
        let sc = Scenario {
            duration_s: 10.0,
            disturbance: DisturbanceKind::None,
            u_max: Some(2.0),
            ..Scenario::default()
        };
        let (tau, lambda) = (5.0_f64, 0.5_f64);
        let t1 = tau * (9.0_f64 / 5.0).ln();
        let (o, _) = simulate(&first_order(tau, lambda, AntiWindup::Conditioned), &sc).unwrap();
        for k in 0..o.t.len() {
            let t = o.t[k];
            let want = if t < t1 {
                2.0 * (1.0 - (-t / tau).exp())
            } else {
                1.0 - (-(t - t1) / lambda).exp() / 9.0
            };
            assert!((o.y[k] - want).abs() < 5e-3, "t {t}: {} vs {want}", o.y[k]);
        }
        let (m, _) = simulate(&first_order(tau, lambda, AntiWindup::Model), &sc).unwrap();
        let last = m.y.len() - 1;
        assert!(
            1.0 - m.y[last] > 0.05,
            "model anti-windup at 10 s: {}",
            m.y[last]
        );
        // Both leave the clamp where the closed forms say.
        let leaves = |o: &crate::imc::simulate::SimOutput| {
            o.t[o.u.iter().position(|u| *u < 2.0 - 1e-9).unwrap()]
        };
        assert!((leaves(&o) - t1).abs() < 0.01, "{}", leaves(&o));
        assert!(
            (leaves(&m) - 9f64.ln() / 2.0).abs() < 0.01,
            "{}",
            leaves(&m)
        );
    }

    #[test]
    fn conditioned_and_model_anti_windup_are_identical_without_saturation() {
        use crate::imc::simulate::{simulate, Scenario};
        for base in [
            Preset::Recommended.spec(),
            Preset::Thesis1dof.spec(),
            Preset::Thesis2dof.spec(),
        ] {
            for u_max in [None, Some(1e9)] {
                let sc = Scenario {
                    u_max,
                    ..Scenario::default()
                };
                let run = |anti_windup| {
                    let d = Design::new(&DesignSpec {
                        anti_windup,
                        ..base.clone()
                    })
                    .unwrap();
                    simulate(&d, &sc).unwrap()
                };
                let (a, fa) = run(AntiWindup::Model);
                let (b, fb) = run(AntiWindup::Conditioned);
                assert_eq!(a, b, "{base:?}");
                assert_eq!(fa, fb);
            }
        }
    }

    #[test]
    fn conditioned_anti_windup_recovers_after_saturation_where_the_model_one_does_not() {
        // The issue's case: lambda = lambda_d = 1, Q_D order 2, command clamped to +-1.5, a
        // load of 1.8 at 45 s (the steady command 1/1.8467 - 1.8 = -1.26 is inside the clamp,
        // so the loop can recover; the transient saturates).
        use crate::imc::simulate::{simulate, Scenario};
        let sc = Scenario {
            disturbance_size: 1.8,
            u_min: Some(-1.5),
            u_max: Some(1.5),
            ..Scenario::default()
        };
        let run = |anti_windup| {
            let d = Design::new(&DesignSpec {
                lambda: 1.0,
                lambda_d: 1.0,
                qd_order: Some(2),
                cancel: Cancel::Slowest,
                anti_windup,
                ..Preset::Recommended.spec()
            })
            .unwrap();
            simulate(&d, &sc).unwrap().1
        };
        let (model, cond) = (run(AntiWindup::Model), run(AntiWindup::Conditioned));
        assert!(
            model.u_peak >= 1.5 && cond.u_peak >= 1.5,
            "the clamp is active"
        );
        assert_eq!(model.recovery_time_s, None, "{model:?}");
        let rec = cond.recovery_time_s.expect("conditioned recovers");
        assert!(rec < 15.0, "{rec}");
        assert!(cond.iae_after_disturbance < 0.5 * model.iae_after_disturbance);
    }

    #[test]
    fn reset_gives_a_bumpless_start() {
        let d = Design::new(&Preset::Recommended.spec()).unwrap();
        let mut c = Controller::new(&d).unwrap();
        for _ in 0..100 {
            let u = c.compute(2.0, 0.3);
            c.commit(u);
        }
        c.reset();
        assert_eq!(c.compute(0.0, 0.0), 0.0);
        assert!(c.commit(0.0).is_some());
        assert!(
            c.commit(0.0).is_none(),
            "commit without compute does nothing"
        );
    }
}
