//! The tyre-road friction curve mu(lambda): Burckhardt's model.
//!
//! `mu(lambda) = c1 (1 - exp(-c2 lambda)) - c3 lambda` for `lambda >= 0`, odd in `lambda`
//! (M. Burckhardt, Fahrwerktechnik: Radschlupf-Regelsysteme, Vogel, 1993; parameter table as
//! reproduced in U. Kiencke and L. Nielsen, Automotive Control Systems, Springer, 2000/2005).
//! With eq 4.3 the longitudinal tyre force is `F = mu(lambda) N`.

use serde::{Deserialize, Serialize};

/// Burckhardt coefficients: `c1` sets the peak, `c2` the initial stiffness (with `c1`),
/// `c3` the fall-off past the peak.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Burckhardt {
    /// Curve height, dimensionless.
    pub c1: f64,
    /// Curve shape (stiffness), dimensionless.
    pub c2: f64,
    /// Slope past the peak, dimensionless.
    pub c3: f64,
}

/// A named road surface with published Burckhardt coefficients.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Surface {
    /// Dry asphalt: c1 1.2801, c2 23.99, c3 0.52 (mu_max 1.17 at slip 0.17).
    DryAsphalt,
    /// Wet asphalt: c1 0.857, c2 33.822, c3 0.347 (mu_max 0.80 at slip 0.13).
    WetAsphalt,
    /// Dry concrete: c1 1.1973, c2 25.168, c3 0.5373 (mu_max 1.09 at slip 0.16).
    DryConcrete,
    /// Snow: c1 0.1946, c2 94.129, c3 0.0646 (mu_max 0.19 at slip 0.06): the low-friction patch.
    Snow,
    /// Ice: c1 0.05, c2 306.39, c3 0 (mu_max 0.05, approached at full slip).
    Ice,
}

impl Surface {
    /// The surface's coefficients.
    pub fn burckhardt(self) -> Burckhardt {
        let (c1, c2, c3) = match self {
            Surface::DryAsphalt => (1.2801, 23.99, 0.52),
            Surface::WetAsphalt => (0.857, 33.822, 0.347),
            Surface::DryConcrete => (1.1973, 25.168, 0.5373),
            Surface::Snow => (0.1946, 94.129, 0.0646),
            Surface::Ice => (0.05, 306.39, 0.0),
        };
        Burckhardt { c1, c2, c3 }
    }
}

impl Burckhardt {
    /// Checks that the curve rises from zero and has a positive peak.
    pub fn validate(&self) -> Result<(), String> {
        let finite = self.c1.is_finite() && self.c2.is_finite() && self.c3.is_finite();
        if !finite || self.c1 <= 0.0 || self.c2 <= 0.0 || self.c3 < 0.0 {
            return Err(format!(
                "Burckhardt coefficients need c1 > 0, c2 > 0, c3 >= 0, got [{}, {}, {}]",
                self.c1, self.c2, self.c3
            ));
        }
        if self.c1 * self.c2 <= self.c3 {
            return Err(format!(
                "Burckhardt curve [{}, {}, {}] never rises (c1 c2 <= c3)",
                self.c1, self.c2, self.c3
            ));
        }
        Ok(())
    }

    /// Friction coefficient at slip `lambda` (clamped to [-1, 1]).
    pub fn mu(&self, lambda: f64) -> f64 {
        let s = lambda.clamp(-1.0, 1.0);
        let a = s.abs();
        s.signum() * (self.c1 * (1.0 - (-self.c2 * a).exp()) - self.c3 * a)
    }

    /// `d mu / d lambda` at `lambda` (even in `lambda`; zero outside [-1, 1]).
    pub fn dmu_dslip(&self, lambda: f64) -> f64 {
        if lambda.abs() > 1.0 {
            return 0.0;
        }
        self.c1 * self.c2 * (-self.c2 * lambda.abs()).exp() - self.c3
    }

    /// `(mu(lambda), d mu / d lambda (lambda))` with one exponential: the same values, to
    /// the bit, as [`Self::mu`] and [`Self::dmu_dslip`] (the plant's inner loop needs both).
    pub fn mu_and_slope(&self, lambda: f64) -> (f64, f64) {
        let s = lambda.clamp(-1.0, 1.0);
        let a = s.abs();
        let e = (-self.c2 * a).exp();
        let mu = s.signum() * (self.c1 * (1.0 - e) - self.c3 * a);
        let slope = if lambda.abs() > 1.0 {
            0.0
        } else {
            self.c1 * self.c2 * e - self.c3
        };
        (mu, slope)
    }

    /// The peak `(lambda*, mu_max)` for positive slip: `lambda* = ln(c1 c2 / c3) / c2`, or
    /// full slip when the curve never falls (`c3 = 0` or the maximum lies beyond 1).
    pub fn peak(&self) -> (f64, f64) {
        let s = if self.c3 > 0.0 {
            ((self.c1 * self.c2 / self.c3).ln() / self.c2).min(1.0)
        } else {
            1.0
        };
        (s, self.mu(s))
    }

    /// The slip on the stable (rising) branch at which `mu(lambda) = mu`, for `0 <= mu <=
    /// mu_max`; `None` above the peak.
    pub fn slip_for_mu(&self, mu: f64) -> Option<f64> {
        let (s_peak, mu_max) = self.peak();
        if !(0.0..=mu_max).contains(&mu) {
            return None;
        }
        let (mut lo, mut hi) = (0.0, s_peak);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.mu(mid) < mu {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(0.5 * (lo + hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peaks_match_the_closed_form() {
        // d mu/d lambda = c1 c2 exp(-c2 l) - c3 = 0 at l* = ln(c1 c2 / c3) / c2.
        let snow = Surface::Snow.burckhardt();
        let (s, mu) = snow.peak();
        let s_want = (0.1946f64 * 94.129 / 0.0646).ln() / 94.129;
        assert!((s - s_want).abs() < 1e-15);
        assert!((mu - 0.19).abs() < 0.001, "snow mu_max {mu}");
        assert!(snow.dmu_dslip(s).abs() < 1e-12);
        let dry = Surface::DryAsphalt.burckhardt();
        let (s, mu) = dry.peak();
        assert!(
            (s - 0.17).abs() < 0.005 && (mu - 1.17).abs() < 0.005,
            "{s} {mu}"
        );
        let (s, mu) = Surface::Ice.burckhardt().peak();
        assert_eq!(s, 1.0);
        assert!((mu - 0.05).abs() < 1e-12);
    }

    #[test]
    fn mu_and_slope_is_mu_and_dmu_to_the_bit() {
        for c in [Surface::DryAsphalt, Surface::Snow, Surface::Ice].map(Surface::burckhardt) {
            for l in [-1.5, -1.0, -0.3, -1e-3, 0.0, 2e-3, 0.17, 0.999, 1.0, 1.2] {
                let (mu, slope) = c.mu_and_slope(l);
                assert_eq!(mu.to_bits(), c.mu(l).to_bits(), "{l}");
                assert_eq!(slope.to_bits(), c.dmu_dslip(l).to_bits(), "{l}");
            }
        }
    }

    #[test]
    fn odd_and_invertible() {
        let c = Surface::WetAsphalt.burckhardt();
        for l in [0.001, 0.01, 0.05, 0.3, 0.9] {
            assert_eq!(c.mu(-l), -c.mu(l));
            assert_eq!(c.dmu_dslip(-l), c.dmu_dslip(l));
        }
        let s = c.slip_for_mu(0.3).unwrap();
        assert!((c.mu(s) - 0.3).abs() < 1e-12);
        assert!(c.slip_for_mu(0.9).is_none());
        // Initial stiffness c1 c2 - c3.
        assert!((c.dmu_dslip(0.0) - (0.857 * 33.822 - 0.347)).abs() < 1e-12);
        assert!(c.validate().is_ok());
        assert!(Burckhardt {
            c1: 0.1,
            c2: 1.0,
            c3: 0.2
        }
        .validate()
        .is_err());
    }
}
