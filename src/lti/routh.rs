//! Model-order reduction by the Routh approximation (Hutton & Friedland, "Routh
//! approximations for reducing order of linear, time-invariant systems", IEEE Trans. Autom.
//! Control 20(3), 1975), in its alpha-beta form.
//!
//! For `G = N/D` with `deg D = n`, work with the reciprocal `G^(s) = (1/s) G(1/s) = Ñ/D̃`,
//! where `D̃(s) = s^n D(1/s)` and `Ñ(s) = s^(n-1) N(1/s)` are the coefficient reversals.
//!
//! - alpha table (the Routh array of `D̃`): `R_0`, `R_1` are the parts of `D̃` with the
//!   parity of `s^n` and `s^(n-1)`; `alpha_i = lead R_(i-1) / lead R_i`,
//!   `R_(i+1) = R_(i-1) - alpha_i s R_i` (each `R_i` has degree `n - i`).
//! - beta table: `N_1`, `N_2` are the parts of `Ñ` with the parity of `s^(n-1)` and
//!   `s^(n-2)`; `beta_i = [s^(n-i)] N_i / lead R_i`, `N_(i+2) = N_i - beta_i R_i`.
//! - the k-th approximant of `G^` is `B_k / A_k` with
//!   `A_k = alpha_k s A_(k-1) + A_(k-2)`, `A_(-1) = A_0 = 1`, and
//!   `B_k = alpha_k s B_(k-1) + B_(k-2) + beta_k`, `B_(-1) = B_0 = 0`;
//!   reversing back gives `G_k(s) = s^(k-1) B_k(1/s) / (s^k A_k(1/s))`.
//!
//! `G` is stable exactly when every `alpha_i > 0` (the Routh criterion), and then every
//! approximant is stable too. `G_k(0) = beta_1 / alpha_1 = G(0)` for every k, and
//! `G_n = G`. A feed-through `G(inf)` is split off first and added back.

use super::error::LtiError;
use super::poly::Poly;
use super::tf::Tf;

/// The alpha and beta parameters of the Routh approximation of a stable, proper `G`.
#[derive(Debug, Clone, PartialEq)]
pub struct RouthTables {
    /// `alpha_1..alpha_n`, all positive.
    pub alpha: Vec<f64>,
    /// `beta_1..beta_n`.
    pub beta: Vec<f64>,
    /// Feed-through `G(inf)` split off before the expansion.
    pub feedthrough: f64,
}

/// Computes the alpha-beta tables; fails for an improper `G`, a constant denominator, or an
/// unstable `G` (some `alpha_i <= 0`, or a zero in the first column of the Routh array).
pub fn routh_tables(g: &Tf) -> Result<RouthTables, LtiError> {
    if !g.is_proper() {
        return Err(LtiError::Improper {
            num_degree: g.num().degree(),
            den_degree: g.den().degree(),
        });
    }
    let n = g.den().degree();
    if n == 0 {
        return Err(LtiError::OrderOutOfRange {
            requested: 0,
            min: 1,
            max: 0,
        });
    }
    let g = g.normalize();
    let den = g.den();
    let feedthrough = g.num().coeff(n);
    // Strictly proper part: N - d D has degree < n.
    let num_sp = g.num() - &den.scale(feedthrough);
    if den.coeff(0) == 0.0 {
        return Err(LtiError::Unstable(
            "pole at s = 0: the Routh approximation needs a stable G".into(),
        ));
    }
    // Reversals as dense ascending vectors: D̃[j] = D[n - j], Ñ[j] = N[n - 1 - j].
    let dt: Vec<f64> = (0..=n).map(|j| den.coeff(n - j)).collect();
    let nt: Vec<f64> = (0..n).map(|j| num_sp.coeff(n - 1 - j)).collect();
    let parity = |v: &[f64], top: usize| -> Vec<f64> {
        (0..=n)
            .map(|j| {
                if j <= top && (top - j).is_multiple_of(2) {
                    v.get(j).copied().unwrap_or(0.0)
                } else {
                    0.0
                }
            })
            .collect()
    };
    // r[i] is R_i (degree n - i); nn[i] is N_i for i >= 1.
    let mut r: Vec<Vec<f64>> = vec![parity(&dt, n), parity(&dt, n - 1)];
    let mut nn: Vec<Vec<f64>> = vec![vec![0.0; n + 1], parity(&nt, n - 1)];
    nn.push(if n >= 2 {
        parity(&nt, n - 2)
    } else {
        vec![0.0; n + 1]
    });
    let mut alpha = Vec::with_capacity(n);
    let mut beta = Vec::with_capacity(n);
    for i in 1..=n {
        let lead_prev = r[i - 1][n - i + 1];
        let lead = r[i][n - i];
        if !(lead_prev != 0.0 && lead != 0.0 && lead / lead_prev > 0.0) {
            return Err(LtiError::Unstable(format!(
                "Routh array first column changes sign or vanishes at row {i}: \
                 the Routh approximation needs a stable G"
            )));
        }
        let a = lead_prev / lead;
        alpha.push(a);
        // R_(i+1) = R_(i-1) - a s R_i
        let mut next = r[i - 1].clone();
        for j in 0..n {
            next[j + 1] -= a * r[i][j];
        }
        next[n - i + 1] = 0.0;
        r.push(next);
        let b = nn[i][n - i] / lead;
        beta.push(b);
        // N_(i+2) = N_i - b R_i
        let mut nnext = nn[i].clone();
        for j in 0..=n {
            nnext[j] -= b * r[i][j];
        }
        nnext[n - i] = 0.0;
        nn.push(nnext);
    }
    Ok(RouthTables {
        alpha,
        beta,
        feedthrough,
    })
}

/// The k-th order Routh approximant of a stable proper `G`, with a monic denominator.
///
/// `k` must be in `1..=n` (`n = deg den`); `k = n` returns `G` itself (normalised).
/// The approximant keeps `G(0)` and is stable.
pub fn routh_reduce(g: &Tf, k: usize) -> Result<Tf, LtiError> {
    let tables = routh_tables(g)?;
    let n = tables.alpha.len();
    if k == 0 || k > n {
        return Err(LtiError::OrderOutOfRange {
            requested: k,
            min: 1,
            max: n,
        });
    }
    if k == n {
        return Ok(g.normalize());
    }
    approximant(&tables, k)
}

/// `G_k` from the tables by the A/B recursions (also valid at `k = n`, where it rebuilds G).
pub(crate) fn approximant(t: &RouthTables, k: usize) -> Result<Tf, LtiError> {
    let s = Poly::x();
    let (mut a_prev, mut a_cur) = (Poly::one(), Poly::one()); // A_(-1), A_0
    let (mut b_prev, mut b_cur) = (Poly::zero(), Poly::zero()); // B_(-1), B_0
    for i in 0..k {
        let a_next = &(&s * &a_cur).scale(t.alpha[i]) + &a_prev;
        let b_next = &(&s * &b_cur).scale(t.alpha[i]) + &b_prev + Poly::constant(t.beta[i]);
        (a_prev, a_cur) = (a_cur, a_next);
        (b_prev, b_cur) = (b_cur, b_next);
    }
    // Reverse: den = s^k A_k(1/s), num = s^(k-1) B_k(1/s).
    let den = Poly::new((0..=k).map(|j| a_cur.coeff(k - j)).collect());
    let num = Poly::new((0..k).map(|j| b_cur.coeff(k - 1 - j)).collect());
    let num = &num + &den.scale(t.feedthrough);
    Ok(Tf::new(num, den)?.normalize())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::test_util::{eq_4_9, tf};

    fn assert_desc(got: &Poly, want: &[f64], tol: f64) {
        let g = got.descending();
        assert_eq!(g.len(), want.len(), "{got} vs {want:?}");
        for (a, b) in g.iter().zip(want) {
            assert!((a - b).abs() <= tol, "{got} vs {want:?}");
        }
    }

    #[test]
    fn tables_by_hand_for_published_example() {
        // (s+2)/(s^3+3s^2+4s+5): D̃ = 5s^3 + 4s^2 + 3s + 1, Ñ = 2s^2 + s.
        // R0 = 5s^3 + 3s, R1 = 4s^2 + 1: alpha1 = 5/4; R2 = 1.75 s: alpha2 = 4/1.75;
        // R3 = 1: alpha3 = 1.75. N1 = 2s^2, N2 = s: beta1 = 1/2, beta2 = 1/1.75,
        // N3 = 2s^2 - 0.5(4s^2 + 1) = -0.5: beta3 = -0.5.
        let t = routh_tables(&tf(&[1.0, 2.0], &[1.0, 3.0, 4.0, 5.0])).unwrap();
        let want_a = [1.25, 4.0 / 1.75, 1.75];
        let want_b = [0.5, 1.0 / 1.75, -0.5];
        for (g, w) in t.alpha.iter().zip(want_a) {
            assert!((g - w).abs() < 1e-14, "{:?}", t.alpha);
        }
        for (g, w) in t.beta.iter().zip(want_b) {
            assert!((g - w).abs() < 1e-14, "{:?}", t.beta);
        }
    }

    #[test]
    fn published_second_order_result() {
        // Hutton & Friedland style textbook example: (s+2)/(s^3+3s^2+4s+5)
        // -> (0.5714 s + 1.143)/(s^2 + 2.286 s + 2.857)
        let r = routh_reduce(&tf(&[1.0, 2.0], &[1.0, 3.0, 4.0, 5.0]), 2).unwrap();
        assert_desc(r.num(), &[0.5714, 1.143], 1e-3);
        assert_desc(r.den(), &[1.0, 2.286, 2.857], 1e-3);
    }

    #[test]
    fn first_order_by_hand() {
        // From the tables above: G_1 = beta1/(s + alpha1) = 0.5/(s + 1.25), G(0) = 0.4.
        let r = routh_reduce(&tf(&[1.0, 2.0], &[1.0, 3.0, 4.0, 5.0]), 1).unwrap();
        assert_desc(r.num(), &[0.5], 1e-15);
        assert_desc(r.den(), &[1.0, 1.25], 1e-15);
        // 1/((s+1)(s+2)): D̃ = 2s^2 + 3s + 1, alpha1 = 2/3, Ñ = s, beta1 = 1/3
        // -> (1/3)/(s + 2/3)
        let r = routh_reduce(&tf(&[1.0], &[1.0, 3.0, 2.0]), 1).unwrap();
        assert_desc(r.num(), &[1.0 / 3.0], 1e-15);
        assert_desc(r.den(), &[1.0, 2.0 / 3.0], 1e-15);
    }

    #[test]
    fn full_order_recursion_rebuilds_g() {
        for g in [
            eq_4_9(),
            tf(&[1.0, 2.0], &[1.0, 3.0, 4.0, 5.0]),
            tf(&[2.0, 1.0, 3.0], &[1.0, 2.0, 3.0]),
        ] {
            let t = routh_tables(&g).unwrap();
            let n = t.alpha.len();
            let back = approximant(&t, n).unwrap();
            let gn = g.normalize();
            for (a, b) in back.num().coeffs().iter().zip(gn.num().coeffs()) {
                assert!((a - b).abs() < 1e-12, "{back} vs {gn}");
            }
            for (a, b) in back.den().coeffs().iter().zip(gn.den().coeffs()) {
                assert!((a - b).abs() < 1e-12, "{back} vs {gn}");
            }
            assert_eq!(routh_reduce(&g, n).unwrap(), gn);
        }
    }

    #[test]
    fn eq_4_9_keeps_dc_gain_and_stability() {
        let g = eq_4_9();
        let dc = g.dc_gain().unwrap();
        for k in 1..=3 {
            let r = routh_reduce(&g, k).unwrap();
            assert_eq!(r.den().degree(), k);
            assert!((r.dc_gain().unwrap() - dc).abs() < 1e-12 * dc, "k={k}: {r}");
            assert!(r.is_stable(), "k={k}: {r}");
        }
    }

    #[test]
    fn biproper_feedthrough_is_kept() {
        // (2s^2 + 3s + 4)/(s^2 + 3s + 2) = 2 + (-3s)/(s^2+3s+2); G(0) = 2, G(inf) = 2.
        let g = tf(&[2.0, 3.0, 4.0], &[1.0, 3.0, 2.0]);
        let r = routh_reduce(&g, 1).unwrap();
        assert!((r.dc_gain().unwrap() - 2.0).abs() < 1e-14);
        assert!((r.num().leading() / r.den().leading() - 2.0).abs() < 1e-14);
    }

    #[test]
    fn errors() {
        // Unstable: s^3 + s^2 + s + 5 has a sign change in the first column.
        assert!(matches!(
            routh_reduce(&tf(&[1.0], &[1.0, 1.0, 1.0, 5.0]), 1),
            Err(LtiError::Unstable(_))
        ));
        assert!(matches!(
            routh_reduce(&tf(&[1.0], &[1.0, -1.0]), 1),
            Err(LtiError::Unstable(_))
        ));
        assert!(matches!(
            routh_reduce(&tf(&[1.0], &[1.0, 1.0, 0.0]), 1),
            Err(LtiError::Unstable(_))
        ));
        // Marginal (zero in the first column): s^2 + 1.
        assert!(matches!(
            routh_reduce(&tf(&[1.0], &[1.0, 0.0, 1.0]), 1),
            Err(LtiError::Unstable(_))
        ));
        assert!(matches!(
            routh_reduce(&eq_4_9(), 0),
            Err(LtiError::OrderOutOfRange {
                requested: 0,
                min: 1,
                max: 4
            })
        ));
        assert!(matches!(
            routh_reduce(&eq_4_9(), 5),
            Err(LtiError::OrderOutOfRange { .. })
        ));
        assert!(matches!(
            routh_reduce(&tf(&[1.0, 0.0, 0.0], &[1.0, 1.0]), 1),
            Err(LtiError::Improper { .. })
        ));
        // A negative leading coefficient is fine (stable -G).
        assert!(routh_reduce(&tf(&[-1.0], &[-1.0, -3.0, -2.0]), 1).is_ok());
    }
}
