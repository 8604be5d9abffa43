//! A complete IMC design from a [`DesignSpec`]: the models, Q, Q_D and noise amplification.

use super::models;
use super::noise::{noise_amplification, peak_gain};
use super::one_dof::design_q;
use super::spec::{DesignSpec, Structure};
use super::two_dof::{design_qd, DisturbanceController, QdRequest};
use super::DesignError;
use crate::lti::Tf;

/// A designed controller, continuous time, and the plant it is meant for.
#[derive(Clone, Debug)]
pub struct Design {
    /// What was asked for.
    pub spec: DesignSpec,
    /// The model of the vehicle in the loop (for validation and simulation).
    pub plant: Tf,
    /// The internal model G_m.
    pub model: Tf,
    /// Set-point controller Q (eq 2.8).
    pub q: Tf,
    /// The order n of Q's filter (eq 2.9).
    pub filter_order: usize,
    /// The model's non-invertible factor G_m^+ (1 here: every model of the thesis is minimum phase).
    pub g_plus: Tf,
    /// Disturbance-rejection controller Q_D (2-DOF only, eq 3.1).
    pub qd: Option<DisturbanceController>,
    /// max_w |Q Q_D(jw)| / |Q Q_D(0)| (the thesis's figure, relative to the DC gain).
    pub noise_amplification: f64,
    /// max_w |Q Q_D(jw)|: plant units of command per m/s of sensor noise, absolute.
    pub noise_gain_peak: f64,
}

impl Design {
    /// Designs Q (and Q_D for 2-DOF) for `spec`.
    pub fn new(spec: &DesignSpec) -> Result<Design, DesignError> {
        if !(spec.rate_hz.is_finite() && spec.rate_hz > 0.0) {
            return Err(DesignError::Parameter(format!(
                "rate must be a positive number of Hz, got {}",
                spec.rate_hz
            )));
        }
        let plant = models::plant(spec)?;
        let model = models::resolve(spec.model, spec.order)?;
        let sp = design_q(&model, spec.lambda)?;
        let qd = match spec.structure {
            Structure::OneDof => None,
            Structure::TwoDof => Some(design_qd(&QdRequest {
                model: &model,
                g_plus: &sp.g_plus,
                lambda_s: spec.lambda,
                filter_order: sp.filter_order,
                lambda_d_s: spec.lambda_d,
                rule: spec.qd_rule,
                cancel: spec.cancel,
                qd_order: spec.qd_order,
            })?),
        };
        let mut d = Design {
            spec: spec.clone(),
            plant,
            model,
            q: sp.q,
            filter_order: sp.filter_order,
            g_plus: sp.g_plus,
            qd,
            noise_amplification: f64::NAN,
            noise_gain_peak: f64::NAN,
        };
        d.noise_gain_peak = peak_gain(&d.feedback_filter());
        d.noise_amplification = noise_amplification(&d.feedback_filter()).ok_or_else(|| {
            DesignError::Parameter("Q Q_D has no finite, non-zero DC gain".into())
        })?;
        Ok(d)
    }

    /// The filter the measured disturbance estimate passes through: Q Q_D (Q for 1-DOF).
    pub fn feedback_filter(&self) -> Tf {
        match &self.qd {
            Some(d) => &self.q * &d.qd,
            None => self.q.clone(),
        }
    }

    /// Q_D, or 1 for the 1-DOF structure.
    pub fn qd_or_one(&self) -> Tf {
        match &self.qd {
            Some(d) => d.qd.clone(),
            None => Tf::gain(1.0).expect("unit gain"),
        }
    }

    /// Controller sample period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.spec.rate_hz
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imc::spec::Preset;

    #[test]
    fn presets_design() {
        for p in [Preset::Thesis1dof, Preset::Thesis2dof, Preset::Recommended] {
            let d = Design::new(&p.spec()).unwrap();
            assert!(d.noise_amplification >= 1.0);
        }
    }

    #[test]
    fn one_dof_noise_amplification_is_the_high_to_low_frequency_gain_of_q() {
        // Q = D_m/(N_m (lambda s + 1)) is biproper for the listing model; its peak gain is at
        // infinity: |Q(inf)|/|Q(0)| = (1/(0.01353*lambda)) / (1.481/0.1899).
        let d = Design::new(&Preset::Thesis1dof.spec()).unwrap();
        let want = (1.0 / (0.01353 * 0.9)) / (1.481 / 0.1899);
        assert!(
            (d.noise_amplification - want).abs() < 1e-6,
            "{}",
            d.noise_amplification
        );
    }
}
