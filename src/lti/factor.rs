//! Minimum-phase / non-minimum-phase factorisation `G = G- G+` for IMC design (eq 2.7).
//!
//! IMC inverts only the part of the model that has a stable inverse: `Q = (G-)^-1 F`
//! (eq 2.8). Everything that would make that inverse unstable, here the right-half-plane
//! (RHP) zeros, goes into `G+`, normalised so `G+(0) = 1`, so that `G-` carries the whole
//! steady-state gain and the IMC loop stays offset-free.
//!
//! Two conventions are in use in the IMC literature; both are provided:
//!
//! - [`Tf::factor_min_phase`] (the default, Morari & Zafiriou, "Robust Process Control",
//!   1989, ch. 4): `G+ = prod_i (-s + z_i) / (s + conj(z_i))`, an all-pass with
//!   `|G+(jw)| = 1`. Each RHP zero is reflected into the left half plane in `G-`, so `G-`
//!   keeps the relative degree of `G` and `|G-(jw)| = |G(jw)|`. This is the factorisation for
//!   which `Q = (G-)^-1 F` is H2-optimal for step inputs, which is why it is the default.
//! - [`Tf::factor_min_phase_polynomial`]: `G+ = prod_i (1 - s/z_i)`, a polynomial; `G-` then
//!   has one fewer zero per RHP zero (higher relative degree, so the filter order needed to
//!   make `Q` proper grows).
//!
//! A zero is "RHP" when `Re z > 1e-10 (1 + |z|)`. Zeros on the imaginary axis cannot be
//! moved into an all-pass (the reflection is the zero itself); they stay in `G-`, whose
//! inverse then has poles on the axis, and the IMC layer must reject or detune such a model.
//! A pure delay is not handled here (there is none in the models this crate uses).

use num_complex::Complex64;

use super::poly::Poly;
use super::tf::Tf;

/// True when `z` counts as a right-half-plane zero for factorisation.
fn is_rhp(z: &Complex64) -> bool {
    z.re > 1e-10 * (1.0 + z.norm())
}

impl Tf {
    /// The right-half-plane zeros of `G`, sorted as by [`Poly::roots`].
    pub fn rhp_zeros(&self) -> Vec<Complex64> {
        self.zeros().into_iter().filter(is_rhp).collect()
    }

    /// True when every finite zero lies strictly in the left half plane, i.e. `1/G` has no
    /// pole on or right of the imaginary axis (poles of `G` are not considered).
    pub fn is_minimum_phase(&self) -> bool {
        self.zeros()
            .iter()
            .all(|z| z.re < -1e-10 * (1.0 + z.norm()))
    }

    /// All-pass IMC factorisation: returns `(G-, G+)` with
    /// `G+ = prod (-s + z) / (s + conj z)` over the RHP zeros `z`, `G+(0) = 1`,
    /// `|G+(jw)| = 1`, and `G- = G / G+` minimum phase with the reflected zeros.
    ///
    /// `G-` keeps the denominator of `G` unchanged (nothing is cancelled), so
    /// `G-(0) = G(0)` and `G- * G+` equals `G` up to round-off. For a minimum-phase `G`
    /// the result is `(G, 1)`.
    pub fn factor_min_phase(&self) -> (Tf, Tf) {
        let rhp = self.rhp_zeros();
        let Some((rest, rhp_factor)) = self.split_numerator(&rhp) else {
            return (self.clone(), unit());
        };
        let reflected: Vec<Complex64> = rhp.iter().map(|z| -z.conj()).collect();
        let mirror = Poly::from_roots(&reflected);
        let sign = if rhp.len().is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        let g_plus = Tf::new(rhp_factor.scale(sign), mirror.clone());
        let g_minus = Tf::new((&rest * &mirror).scale(sign), self.den().clone());
        match (g_minus, g_plus) {
            (Ok(m), Ok(p)) => (m, p),
            _ => (self.clone(), unit()),
        }
    }

    /// Polynomial IMC factorisation: returns `(G-, G+)` with `G+ = prod (1 - s/z)` over the
    /// RHP zeros (so `G+(0) = 1`) and `G- = G / G+`, whose numerator lacks those zeros.
    /// For a minimum-phase `G` the result is `(G, 1)`.
    pub fn factor_min_phase_polynomial(&self) -> (Tf, Tf) {
        let rhp = self.rhp_zeros();
        let Some((rest, rhp_factor)) = self.split_numerator(&rhp) else {
            return (self.clone(), unit());
        };
        // prod (s - z) = prod(-z) * prod(1 - s/z), and prod(-z) is its constant term.
        let c0 = rhp_factor.coeff(0);
        let g_plus = Tf::new(rhp_factor.scale(1.0 / c0), Poly::one());
        let g_minus = Tf::new(rest.scale(c0), self.den().clone());
        match (g_minus, g_plus) {
            (Ok(m), Ok(p)) => (m, p),
            _ => (self.clone(), unit()),
        }
    }

    /// Splits the numerator into `rest * prod (s - z)` over `rhp`; `None` when `rhp` is
    /// empty.
    fn split_numerator(&self, rhp: &[Complex64]) -> Option<(Poly, Poly)> {
        if rhp.is_empty() {
            return None;
        }
        let rhp_factor = Poly::from_roots(rhp);
        // The remainder is round-off only: the factor's roots are roots of num.
        let (rest, _) = self.num().div_rem(&rhp_factor).ok()?;
        Some((rest, rhp_factor))
    }
}

fn unit() -> Tf {
    Tf::new(Poly::one(), Poly::one()).expect("1/1 is a valid transfer function")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::test_util::tf;

    fn check_product(g: &Tf, gm: &Tf, gp: &Tf) {
        for w in [0.0, 0.1, 0.7, 2.0, 15.0] {
            let s = Complex64::new(0.05, w);
            let lhs = gm.eval(s) * gp.eval(s);
            assert!(
                (lhs - g.eval(s)).norm() < 1e-10 * (1.0 + g.eval(s).norm()),
                "at {s}"
            );
        }
    }

    #[test]
    fn minimum_phase_gives_unit_g_plus() {
        let g = tf(&[1.0, 3.0], &[1.0, 2.0, 5.0]);
        let (gm, gp) = g.factor_min_phase();
        assert_eq!(gm, g);
        assert_eq!(gp.eval(Complex64::new(0.3, 2.0)), Complex64::new(1.0, 0.0));
        let (gm2, gp2) = g.factor_min_phase_polynomial();
        assert_eq!(gm2, g);
        assert_eq!(gp2.relative_degree(), 0);
        assert!(g.is_minimum_phase());
    }

    #[test]
    fn thesis_eq_4_12_numerator_is_minimum_phase() {
        // eq 4.10: the zero of 0.01353 s + 0.1899 is at s = -14.04 (left half plane), so
        // the correct factorisation puts nothing in G+ (the thesis's eq 4.11/4.12 split is
        // not a minimum-phase/non-minimum-phase split).
        let g = tf(&[0.01353, 0.1899], &[1.0, 2.714, 1.48]);
        assert!(g.is_minimum_phase());
        let (gm, _) = g.factor_min_phase();
        assert_eq!(gm, g);
    }

    #[test]
    fn single_rhp_zero_all_pass() {
        // G = 2(-s + 1)/((s+1)(s+2)) -> G+ = (-s+1)/(s+1), G- = 2(s+1)/((s+1)(s+2)) = 2/(s+2)
        let g = tf(&[-2.0, 2.0], &[1.0, 3.0, 2.0]);
        assert_eq!(g.rhp_zeros().len(), 1);
        let (gm, gp) = g.factor_min_phase();
        check_product(&g, &gm, &gp);
        assert!((gp.dc_gain().unwrap() - 1.0).abs() < 1e-14);
        assert!((gm.dc_gain().unwrap() - 1.0).abs() < 1e-14);
        for w in [0.1, 1.0, 10.0] {
            assert!((gp.freq_response(w).norm() - 1.0).abs() < 1e-13);
        }
        assert!(gm.is_minimum_phase());
        assert_eq!(gm.relative_degree(), g.relative_degree());
        let r = gm.minreal(1e-8);
        assert_eq!(r.den().descending(), vec![1.0, 2.0]);
        assert!((r.num().coeff(0) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn complex_rhp_pair_all_pass() {
        // num (s^2 - 2s + 5)(s + 3): zeros 1 +- 2j (RHP) and -3.
        let num = &Poly::from_descending(&[1.0, -2.0, 5.0]) * &Poly::from_descending(&[1.0, 3.0]);
        let den = Poly::from_descending(&[1.0, 6.0, 11.0, 6.0, 0.5]);
        let g = Tf::new(num, den).unwrap();
        let (gm, gp) = g.factor_min_phase();
        check_product(&g, &gm, &gp);
        // G+ = (s^2 - 2s + 5)/(s^2 + 2s + 5)
        let n = gp.num().descending();
        let d = gp.den().descending();
        for (a, b) in n.iter().zip([1.0, -2.0, 5.0]) {
            assert!((a - b).abs() < 1e-12, "{n:?}");
        }
        for (a, b) in d.iter().zip([1.0, 2.0, 5.0]) {
            assert!((a - b).abs() < 1e-12, "{d:?}");
        }
        assert!(gm.is_minimum_phase());
        assert!((gm.dc_gain().unwrap() - g.dc_gain().unwrap()).abs() < 1e-12);
    }

    #[test]
    fn polynomial_convention() {
        // G = (-s + 2)/((s+1)^2) -> G+ = 1 - s/2, G- = 2/((s+1)^2)
        let g = tf(&[-1.0, 2.0], &[1.0, 2.0, 1.0]);
        let (gm, gp) = g.factor_min_phase_polynomial();
        check_product(&g, &gm, &gp);
        assert_eq!(gp.den().descending(), vec![1.0]);
        let n = gp.num().descending();
        assert!((n[0] + 0.5).abs() < 1e-14 && (n[1] - 1.0).abs() < 1e-14);
        assert_eq!(gm.num().degree(), 0);
        assert!((gm.num().coeff(0) - 2.0).abs() < 1e-13);
        assert_eq!(gm.relative_degree(), 2);
    }

    #[test]
    fn imaginary_axis_zero_stays_in_g_minus() {
        let g = tf(&[1.0, 0.0, 4.0], &[1.0, 3.0, 3.0, 1.0]);
        assert!(g.rhp_zeros().is_empty());
        assert!(!g.is_minimum_phase());
        let (gm, _) = g.factor_min_phase();
        assert_eq!(gm, g);
    }
}
