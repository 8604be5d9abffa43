//! The vehicle speed models of the thesis, and the reduced models derived from the full one.
//!
//! Every model maps actuator effort u (eq 4.9's input, "plant units"; the daemon scales it to
//! throttle/brake percent) to the speed deviation y in m/s around an operating point.

use super::spec::{DesignSpec, ModelChoice};
use super::DesignError;
use crate::lti::{LtiError, Tf};

/// Eq 4.9 numerator, descending powers of s.
pub const FULL_NUM: [f64; 3] = [0.64, 0.4104, 0.0783];
/// Eq 4.9 denominator, descending powers of s.
pub const FULL_DEN: [f64; 5] = [1.0, 1.489, 0.768, 0.0954, 0.0424];
/// The MATLAB listing's model numerator (the same as eq 4.10's).
pub const LISTING_NUM: [f64; 2] = [0.01353, 0.1899];
/// The MATLAB listing's model denominator.
pub const LISTING_DEN: [f64; 3] = [1.0, 2.174, 1.481];
/// Eq 4.10 as printed: 2.714 / 1.48 where the listing has 2.174 / 1.481 (a digit transposition).
pub const EQ410_DEN: [f64; 3] = [1.0, 2.714, 1.48];

/// The full fourth-order plant of eq 4.9.
pub fn full() -> Tf {
    fixed(&FULL_NUM, &FULL_DEN)
}

/// The MATLAB listing's second-order model.
pub fn listing() -> Tf {
    fixed(&LISTING_NUM, &LISTING_DEN)
}

/// Eq 4.10 as printed.
pub fn eq410() -> Tf {
    fixed(&LISTING_NUM, &EQ410_DEN)
}

fn fixed(num: &[f64], den: &[f64]) -> Tf {
    // The coefficients are constants of this file with a non-zero denominator.
    Tf::from_descending(num, den).expect("constant model is well formed")
}

/// The most coefficients a polynomial given by the user may have (degree 20): the discrete
/// loop's matrices grow with it, and past it the roots are not worth reading.
pub const MAX_COEFFICIENTS: usize = 21;

/// A plant given by its coefficients, highest power of s first (continuous time), checked:
/// none empty, every one finite, non-zero leading coefficients, and strictly proper (the
/// loop the daemon runs needs a plant with no direct feed-through). Each error is one line
/// that names the polynomial and the coefficient.
pub fn from_coefficients(num: &[f64], den: &[f64]) -> Result<Tf, DesignError> {
    let bad = |m: String| Err(DesignError::Parameter(m));
    for (what, c) in [("numerator", num), ("denominator", den)] {
        if c.is_empty() {
            return bad(format!("plant {what}: no coefficients"));
        }
        if c.len() > MAX_COEFFICIENTS {
            return bad(format!(
                "plant {what}: {} coefficients, at most {MAX_COEFFICIENTS} (degree {})",
                c.len(),
                MAX_COEFFICIENTS - 1
            ));
        }
        if let Some((i, x)) = c.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return bad(format!(
                "plant {what}: coefficient {} is {x}, not a finite number",
                i + 1
            ));
        }
        if c[0] == 0.0 {
            return bad(format!(
                "plant {what}: the leading coefficient (highest power of s first) is zero"
            ));
        }
    }
    if num.len() > den.len() {
        return bad(format!(
            "plant is improper: numerator degree {} above denominator degree {}",
            num.len() - 1,
            den.len() - 1
        ));
    }
    if num.len() == den.len() {
        return bad(format!(
            "plant is not strictly proper (numerator and denominator both of degree {}): the loop needs a plant with no direct feed-through",
            den.len() - 1
        ));
    }
    Ok(Tf::from_descending(num, den)?)
}

/// The plant in the loop that `spec` asks for: its coefficients when given, else the named
/// model.
pub fn plant(spec: &DesignSpec) -> Result<Tf, DesignError> {
    match (&spec.plant_num, &spec.plant_den) {
        (Some(n), Some(d)) => from_coefficients(n, d),
        (None, None) => Ok(resolve(spec.plant, spec.order)?),
        (Some(_), None) => Err(DesignError::Parameter(
            "plant numerator given without a denominator (give both, or neither)".into(),
        )),
        (None, Some(_)) => Err(DesignError::Parameter(
            "plant denominator given without a numerator (give both, or neither)".into(),
        )),
    }
}

/// The model a choice names; `routh` and `pade` reduce the full plant to `order`.
pub fn resolve(choice: ModelChoice, order: usize) -> Result<Tf, LtiError> {
    match choice {
        ModelChoice::Full => Ok(full()),
        ModelChoice::Listing => Ok(listing()),
        ModelChoice::Eq410 => Ok(eq410()),
        ModelChoice::Routh => crate::lti::routh_reduce(&full(), order),
        ModelChoice::Pade => crate::lti::pade_reduce(&full(), order),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn listing_dc_gain_is_fourteen_times_smaller_than_the_full_plant() {
        // 0.0783/0.0424 = 1.8467; 0.1899/1.481 = 0.12822; ratio 14.40.
        let full = full().dc_gain().unwrap();
        let listing = listing().dc_gain().unwrap();
        assert!((full - 0.0783 / 0.0424).abs() < 1e-12);
        assert!((full / listing - 14.40).abs() < 0.01);
    }

    #[test]
    fn coefficients_give_the_plant_and_bad_ones_a_one_line_error() {
        let g = from_coefficients(&FULL_NUM, &FULL_DEN).unwrap();
        assert_eq!(g, full());
        let cases: [(&[f64], &[f64], &str); 7] = [
            (&[], &[1.0, 1.0], "plant numerator: no coefficients"),
            (&[1.0], &[], "plant denominator: no coefficients"),
            (
                &[1.0],
                &[1.0, f64::NAN],
                "plant denominator: coefficient 2 is NaN",
            ),
            (
                &[f64::INFINITY],
                &[1.0, 1.0],
                "plant numerator: coefficient 1 is inf",
            ),
            (
                &[1.0],
                &[0.0, 1.0, 1.0],
                "plant denominator: the leading coefficient",
            ),
            (
                &[1.0, 0.0, 1.0],
                &[1.0, 1.0],
                "plant is improper: numerator degree 2 above denominator degree 1",
            ),
            (&[1.0, 1.0], &[1.0, 2.0], "plant is not strictly proper"),
        ];
        for (n, d, want) in cases {
            let e = from_coefficients(n, d).unwrap_err().to_string();
            assert!(e.starts_with(want), "{n:?}/{d:?}: {e}");
            assert!(!e.contains('\n'));
        }
    }

    #[test]
    fn reduced_models_keep_the_full_dc_gain() {
        for choice in [ModelChoice::Routh, ModelChoice::Pade] {
            let m = resolve(choice, 2).unwrap();
            assert_eq!(m.den().degree(), 2);
            assert!((m.dc_gain().unwrap() - full().dc_gain().unwrap()).abs() < 1e-9);
        }
    }
}
