//! The set-point controller Q = (G_m^-)^-1 F (eqs 2.7-2.9).

use super::filter::imc_filter;
use super::DesignError;
use crate::lti::Tf;

/// The set-point controller and what it was built from.
#[derive(Clone, Debug)]
pub struct SetpointController {
    /// Q(s).
    pub q: Tf,
    /// The filter order n: the relative degree of G_m^- (so Q is biproper).
    pub filter_order: usize,
    /// The non-invertible part G_m^+ (1 for a minimum-phase model).
    pub g_plus: Tf,
}

/// Q = (G_m^-)^-1 F with F = 1/(lambda s + 1)^n, n = relative degree of G_m^- (eq 2.8, 2.9).
///
/// RHP zeros of the model go into the all-pass G_m^+ (eq 2.7) and are not inverted.
pub fn design_q(model: &Tf, lambda_s: f64) -> Result<SetpointController, DesignError> {
    if !(lambda_s.is_finite() && lambda_s > 0.0) {
        return Err(DesignError::Parameter(format!(
            "lambda must be a positive number of seconds, got {lambda_s}"
        )));
    }
    if !model.is_stable() {
        return Err(DesignError::UnstableModel);
    }
    let (g_minus, g_plus) = model.factor_min_phase();
    let rel = g_minus.relative_degree();
    if rel < 0 {
        return Err(DesignError::Parameter(
            "the internal model is improper".into(),
        ));
    }
    let n = rel as usize;
    let q = &g_minus.inv()? * &imc_filter(lambda_s, n);
    Ok(SetpointController {
        q,
        filter_order: n,
        g_plus,
    })
}

/// For tests: the 1-DOF IMC design of G = G_m = K/(tau s + 1) under `spec` (its `lambda`),
/// the loop whose figures have closed forms (Q = (tau s + 1)/(K (lambda s + 1)), L =
/// 1/(lambda s)).
#[cfg(test)]
pub(crate) fn first_order_design(k: f64, tau: f64, spec: super::DesignSpec) -> super::Design {
    let g = Tf::from_descending(&[k], &[tau, 1.0]).unwrap();
    let q = design_q(&g, spec.lambda).unwrap();
    super::Design {
        spec,
        plant: g.clone(),
        model: g,
        q: q.q,
        filter_order: 1,
        g_plus: q.g_plus,
        qd: None,
        noise_amplification: 1.0,
        noise_gain_peak: 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imc::models;

    #[test]
    fn thesis_eq_4_13_is_the_listing_design_at_lambda_0_9() {
        // Eq 4.13: Q = (s^2 + 2.174 s + 1.481)/(0.01218 s^2 + 0.1844 s + 0.1899), stated for
        // lambda = 0.53112 but computed with the listing's lambda = 0.9:
        // 0.01353*0.9 = 0.012177, 0.01353 + 0.1899*0.9 = 0.18444.
        let q = design_q(&models::listing(), 0.9).unwrap().q;
        let k = 1.0 / q.num().leading();
        let num = q.num().scale(k).descending();
        let den = q.den().scale(k).descending();
        assert_eq!(num.len(), 3);
        for (a, b) in num.iter().zip([1.0, 2.174, 1.481]) {
            assert!((a - b).abs() < 1e-12);
        }
        for (a, b) in den.iter().zip([0.01218, 0.1844, 0.1899]) {
            assert!((a - b).abs() < 6e-5, "{a} vs {b}");
        }
        // The lambda the text names gives a visibly different denominator.
        let q2 = design_q(&models::listing(), 0.53112).unwrap().q;
        let d2 = q2.den().scale(1.0 / q2.num().leading()).descending();
        assert!((d2[0] - 0.01218).abs() > 0.004);
    }

    #[test]
    fn nominal_identity_gm_q_equals_the_filter() {
        // With a minimum-phase model, G_m Q = F exactly: check at a few frequencies.
        let g = models::full();
        let d = design_q(&g, 1.3).unwrap();
        assert_eq!(d.filter_order, 2);
        for w in [0.0, 0.1, 1.0, 10.0] {
            let lhs = g.freq_response(w) * d.q.freq_response(w);
            let f = imc_filter(1.3, 2).freq_response(w);
            assert!((lhs - f).norm() < 1e-12);
        }
    }

    #[test]
    fn rhp_zero_is_not_inverted() {
        // G = (1 - s)/(s + 1)^2: Q must be stable; G Q = F * G+ with the all-pass G+.
        let g = Tf::from_descending(&[-1.0, 1.0], &[1.0, 2.0, 1.0]).unwrap();
        let d = design_q(&g, 0.5).unwrap();
        assert!(d.q.is_stable());
        let w = 0.7;
        let gq = g.freq_response(w) * d.q.freq_response(w);
        let want = imc_filter(0.5, d.filter_order).freq_response(w) * d.g_plus.freq_response(w);
        assert!((gq - want).norm() < 1e-12);
        assert!((d.g_plus.freq_response(w).norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_lambda_is_refused() {
        assert!(design_q(&models::listing(), 0.0).is_err());
        assert!(design_q(&models::listing(), f64::NAN).is_err());
    }
}
