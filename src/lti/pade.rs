//! Model-order reduction by Pade approximation about `s = 0` (time-moment matching).
//!
//! Write `G(s) = c_0 + c_1 s + c_2 s^2 + ...` (the `c_j` are the time moments up to the
//! factor `(-1)^j / j!`). The order-k approximant
//! `R_k = (p_0 + ... + p_(k-1) s^(k-1)) / (1 + q_1 s + ... + q_k s^k)` matches
//! `c_0 .. c_(2k-1)`: from `den * G = num + O(s^(2k))`,
//!
//! - `c_j + sum_(i=1..k) q_i c_(j-i) = 0` for `j = k .. 2k-1` (k equations for the q), then
//! - `p_j = c_j + sum_(i=1..min(j,k)) q_i c_(j-i)` for `j = 0 .. k-1`.
//!
//! Matching `c_0` keeps the DC gain. Unlike the Routh approximation, a Pade approximant of a
//! stable `G` can be unstable: check [`Tf::is_stable`] on the result (it is not hidden).

use nalgebra::{DMatrix, DVector};

use super::error::LtiError;
use super::poly::Poly;
use super::tf::Tf;

/// Power-series coefficients `c_0 .. c_(n-1)` of `G` about `s = 0`; fails when `G` has a pole
/// at the origin. Same as [`Tf::series_coeffs`].
pub fn series_coeffs(g: &Tf, n: usize) -> Result<Vec<f64>, LtiError> {
    g.series_coeffs(n)
}

/// The k-th order Pade approximant of `G` about `s = 0` (denominator degree k, numerator
/// degree k-1), returned with a monic denominator.
///
/// `k` must be in `1..=n` (`n = deg den`). Fails when `G(0)` is infinite or when the moment
/// equations are singular (no approximant of that exact structure exists).
pub fn pade_reduce(g: &Tf, k: usize) -> Result<Tf, LtiError> {
    let n = g.den().degree();
    if k == 0 || k > n {
        return Err(LtiError::OrderOutOfRange {
            requested: k,
            min: 1,
            max: n,
        });
    }
    let c = g.series_coeffs(2 * k)?;
    let at = |j: isize| if j < 0 { 0.0 } else { c[j as usize] };
    // Rows j = k..2k-1, columns q_1..q_k: sum_i q_i c_(j-i) = -c_j
    let m = DMatrix::from_fn(k, k, |r, col| at((k + r) as isize - (col as isize + 1)));
    let rhs = DVector::from_fn(k, |r, _| -c[k + r]);
    let q = solve(m, rhs)?;
    let mut den = vec![1.0];
    den.extend(q.iter());
    let num: Vec<f64> = (0..k)
        .map(|j| c[j] + (1..=j.min(k)).map(|i| q[i - 1] * c[j - i]).sum::<f64>())
        .collect();
    let den = Poly::new(den);
    if den.is_zero() {
        return Err(LtiError::Singular("Pade denominator vanished".into()));
    }
    Ok(Tf::new(Poly::new(num), den)?.normalize())
}

fn solve(m: DMatrix<f64>, rhs: DVector<f64>) -> Result<DVector<f64>, LtiError> {
    let k = m.nrows();
    let scale = m.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let lu = m.lu();
    // Reject numerically singular systems: the LU pivots tell how close to singular it is.
    let u = lu.u();
    let min_pivot = (0..k)
        .map(|i| u[(i, i)].abs())
        .fold(f64::INFINITY, f64::min);
    if scale == 0.0 || min_pivot <= 1e-13 * scale {
        return Err(LtiError::Singular(
            "moment equations of the Pade approximation are singular".into(),
        ));
    }
    lu.solve(&rhs).ok_or_else(|| {
        LtiError::Singular("moment equations of the Pade approximation are singular".into())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::test_util::{eq_4_9, tf};

    /// Series of 1/((s+1)(s+2)(s+3)) from its partial fractions
    /// 1/2/(s+1) - 1/(s+2) + 1/2/(s+3) and 1/(s+a) = sum (-1)^j s^j / a^(j+1).
    fn triple_series(j: usize) -> f64 {
        let sign = if j.is_multiple_of(2) { 1.0 } else { -1.0 };
        let p = |a: f64| a.powi(-(j as i32 + 1));
        sign * (0.5 * p(1.0) - p(2.0) + 0.5 * p(3.0))
    }

    fn triple() -> Tf {
        tf(&[1.0], &[1.0, 6.0, 11.0, 6.0])
    }

    #[test]
    fn series_against_partial_fractions() {
        let c = series_coeffs(&triple(), 8).unwrap();
        for (j, cj) in c.iter().enumerate() {
            assert!((cj - triple_series(j)).abs() < 1e-15, "j={j}");
        }
    }

    #[test]
    fn first_order_is_sum_of_time_constants() {
        // k = 1: K/(1 + T s) with K = G(0) = 1/6 and T = -c1/c0 = 1 + 1/2 + 1/3 = 11/6,
        // i.e. 1/(6 + 11 s) = (1/11)/(s + 6/11).
        let r = pade_reduce(&triple(), 1).unwrap();
        assert!((r.num().coeff(0) - 1.0 / 11.0).abs() < 1e-15);
        assert!((r.den().coeff(0) - 6.0 / 11.0).abs() < 1e-15);
    }

    #[test]
    fn second_order_by_cramer() {
        // Solve c2 + q1 c1 + q2 c0 = 0, c3 + q1 c2 + q2 c1 = 0 by Cramer's rule on the
        // partial-fraction moments, then p0 = c0, p1 = c1 + q1 c0.
        let c: Vec<f64> = (0..4).map(triple_series).collect();
        let det = c[1] * c[1] - c[0] * c[2];
        let q1 = (-c[2] * c[1] + c[3] * c[0]) / det;
        let q2 = (-c[1] * c[3] + c[2] * c[2]) / det;
        assert!((c[2] + q1 * c[1] + q2 * c[0]).abs() < 1e-14);
        let (p0, p1) = (c[0], c[1] + q1 * c[0]);
        let r = pade_reduce(&triple(), 2).unwrap();
        // r is monic: divide the hand result by q2.
        let want_num = [p1 / q2, p0 / q2];
        let want_den = [1.0, q1 / q2, 1.0 / q2];
        for (g, w) in r.num().descending().iter().zip(want_num) {
            assert!((g - w).abs() < 1e-12, "{r}");
        }
        for (g, w) in r.den().descending().iter().zip(want_den) {
            assert!((g - w).abs() < 1e-12, "{r}");
        }
        // Moments of the result match the first 4 of G.
        let cr = series_coeffs(&r, 4).unwrap();
        for j in 0..4 {
            assert!((cr[j] - c[j]).abs() < 1e-13, "j={j}");
        }
        assert!(r.is_stable());
    }

    #[test]
    fn full_order_reproduces_g() {
        let g = eq_4_9();
        let r = pade_reduce(&g, 4).unwrap();
        let gn = g.normalize();
        for (a, b) in r.den().coeffs().iter().zip(gn.den().coeffs()) {
            assert!((a - b).abs() < 1e-9, "{r}");
        }
        for j in 0..3 {
            assert!((r.num().coeff(j) - gn.num().coeff(j)).abs() < 1e-9, "{r}");
        }
        assert!(r.num().coeff(3).abs() < 1e-9);
    }

    #[test]
    fn eq_4_9_moments_and_dc_gain() {
        let g = eq_4_9();
        let cg = series_coeffs(&g, 8).unwrap();
        for k in 1..=3 {
            let r = pade_reduce(&g, k).unwrap();
            let cr = series_coeffs(&r, 2 * k).unwrap();
            for j in 0..2 * k {
                assert!(
                    (cr[j] - cg[j]).abs() < 1e-9 * (1.0 + cg[j].abs()),
                    "k={k} j={j}: {} vs {}",
                    cr[j],
                    cg[j]
                );
            }
            assert!((r.dc_gain().unwrap() - g.dc_gain().unwrap()).abs() < 1e-12);
        }
    }

    #[test]
    fn unstable_approximant_is_reported_not_hidden() {
        // A lightly damped, slow-zero system whose low-order moment match goes unstable:
        // G = (1 + 10 s)/((1 + s)(1 + 0.1 s + s^2)); c0 = 1, c1 = 10 - 1.1 = 8.9 > 0 so the
        // first-order approximant 1/(1 - 8.9 s) has a right-half-plane pole.
        let g = Tf::new(
            Poly::new(vec![1.0, 10.0]),
            &Poly::new(vec![1.0, 1.0]) * &Poly::new(vec![1.0, 0.1, 1.0]),
        )
        .unwrap();
        assert!(g.is_stable());
        let c = series_coeffs(&g, 2).unwrap();
        assert!((c[0] - 1.0).abs() < 1e-15 && (c[1] - 8.9).abs() < 1e-14);
        let r = pade_reduce(&g, 1).unwrap();
        assert!(!r.is_stable());
        assert!((r.den().coeff(0) + 1.0 / 8.9).abs() < 1e-14);
    }

    #[test]
    fn errors() {
        assert!(matches!(
            pade_reduce(&eq_4_9(), 0),
            Err(LtiError::OrderOutOfRange { .. })
        ));
        assert!(matches!(
            pade_reduce(&eq_4_9(), 5),
            Err(LtiError::OrderOutOfRange { .. })
        ));
        assert!(pade_reduce(&tf(&[1.0], &[1.0, 1.0, 0.0]), 1).is_err());
        // G = (1 + 2s)/((1 + 2s)(1 - s)) is really first order: c = 1, 1, 1, 1, so the k = 2
        // moment matrix [[c1, c0], [c2, c1]] is singular.
        let g = tf(&[2.0, 1.0], &[-2.0, 1.0, 1.0]);
        assert_eq!(series_coeffs(&g, 4).unwrap(), vec![1.0, 1.0, 1.0, 1.0]);
        assert!(matches!(pade_reduce(&g, 2), Err(LtiError::Singular(_))));
    }
}
