//! Noise amplification of the feedback path, max_w |Q Q_D(jw)| / |Q Q_D(0)| (chapter 3: the
//! thesis asks for less than 20).

use crate::lti::Tf;

/// The thesis's bound on noise amplification.
pub const NOISE_LIMIT: f64 = 20.0;

/// max over w >= 0 of |H(jw)| / |H(0)|, including the limit w -> infinity.
pub fn noise_amplification(h: &Tf) -> Option<f64> {
    let h0 = h.dc_gain()?.abs();
    if h0 == 0.0 || !h0.is_finite() {
        return None;
    }
    Some(peak_gain(h) / h0)
}

/// max over w >= 0 of |H(jw)|, including the limit w -> infinity: the absolute gain from
/// sensor noise to the command.
///
/// A log grid from 1e-5 to 1e6 rad/s (40 points a decade) finds the peak's neighbourhood, then
/// golden-section search refines it; for a biproper H the high-frequency limit is included
/// exactly from the leading coefficients.
pub fn peak_gain(h: &Tf) -> f64 {
    let high = (h.relative_degree() == 0).then(|| (h.num().leading() / h.den().leading()).abs());
    peak_of(&|w| h.freq_response(w).norm(), high)
}

/// max over w >= 0 of `mag(w)` on the grid and search of [`peak_gain`], and `high_freq_limit`
/// (the limit w -> infinity) when there is one: for responses no polynomial holds (a transport
/// delay).
pub fn peak_of(mag: &dyn Fn(f64) -> f64, high_freq_limit: Option<f64>) -> f64 {
    let (lo, hi, per_decade) = (-5.0_f64, 6.0_f64, 40);
    let n = ((hi - lo) * per_decade as f64) as usize;
    let grid: Vec<f64> = (0..=n)
        .map(|k| 10f64.powf(lo + k as f64 / per_decade as f64))
        .collect();
    let (mut k_best, mut m_best) = (0, mag(grid[0]));
    for (k, &w) in grid.iter().enumerate() {
        let m = mag(w);
        if m > m_best {
            k_best = k;
            m_best = m;
        }
    }
    // Refine in log w between the neighbours of the best grid point.
    let (mut a, mut b) = (
        grid[k_best.saturating_sub(1)].ln(),
        grid[(k_best + 1).min(n)].ln(),
    );
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if mag(c.exp()) > mag(d.exp()) {
            b = d;
        } else {
            a = c;
        }
    }
    m_best = m_best.max(mag((0.5 * (a + b)).exp()));
    if let Some(limit) = high_freq_limit {
        m_best = m_best.max(limit);
    }
    m_best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms() {
        // Lead (10 s + 1)/(s + 1): sup is the high-frequency gain 10.
        let lead = Tf::from_descending(&[10.0, 1.0], &[1.0, 1.0]).unwrap();
        assert!((noise_amplification(&lead).unwrap() - 10.0).abs() < 1e-9);
        // A low-pass never amplifies: 1.
        let lag = Tf::from_descending(&[1.0], &[1.0, 1.0]).unwrap();
        assert!((noise_amplification(&lag).unwrap() - 1.0).abs() < 1e-9);
        // Resonance w_n = 1, zeta = 0.1: peak 1/(2 zeta sqrt(1 - zeta^2)) = 5.0252.
        let z: f64 = 0.1;
        let res = Tf::from_descending(&[1.0], &[1.0, 2.0 * z, 1.0]).unwrap();
        let want = 1.0 / (2.0 * z * (1.0 - z * z).sqrt());
        assert!((noise_amplification(&res).unwrap() - want).abs() < 1e-6);
    }
}
