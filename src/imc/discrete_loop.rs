//! The loop the daemon runs, in discrete time: the Tustin controller of
//! [`super::controller`] at the design's rate, the plant discretised by zero-order hold (the
//! command is held between samples) and a transport delay of whole samples, as one closed-loop
//! state matrix. Its spectral radius decides stability: a design whose continuous-time loop is
//! stable can still diverge at the loop rate (a fast lambda at 100 Hz), and only this matrix
//! says so.
//!
//! States, in order: Q, Q_D (2-DOF only), the internal model G_m, the plant, then the delay
//! line (oldest command last). The controller's algebraic loop is solved exactly as
//! [`super::Controller::compute`] solves it:
//!
//! ```text
//! u = [C_q x_q + q0 (r - C_d x_d - qd0 (y - C_m x_m))] / (1 - q0 qd0 m0),   y = C_p x_p
//! ```

use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::Serialize;

use super::design::Design;
use super::DesignError;
use crate::lti::{c2d_tustin_ss, c2d_zoh, DiscreteSs, Ss, Tf};

/// The transport delay the daemon's loop is validated with, samples: the command computed
/// from the measurement of tick k reaches the plant by tick k + 1 at the latest.
pub const DAEMON_DELAY_SAMPLES: usize = 1;

/// The discrete closed loop x' = A x + B r, y = C x (no disturbance, no clamps).
#[derive(Clone, Debug)]
pub struct DiscreteLoop {
    /// Closed-loop state matrix.
    pub a: DMatrix<f64>,
    /// Set-point input column.
    pub b_r: DMatrix<f64>,
    /// The measured speed row.
    pub c_y: DMatrix<f64>,
    /// Sample time, s.
    pub ts_s: f64,
    /// Transport delay, samples.
    pub delay_samples: usize,
}

/// A z-plane pole, with its continuous-time equivalent s = ln(z) / T for reading.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ZPole {
    /// Real part of z.
    pub re: f64,
    /// Imaginary part of z.
    pub im: f64,
    /// |z|: above 1 the mode grows.
    pub magnitude: f64,
    /// Growth (> 0) or decay (< 0) rate, Re ln(z) / T, 1/s.
    pub s_re: f64,
    /// Oscillation, |arg z| / T, rad/s.
    pub s_im: f64,
}

impl ZPole {
    fn new(z: Complex64, ts_s: f64) -> ZPole {
        let s = z.ln() / ts_s;
        ZPole {
            re: z.re,
            im: z.im,
            magnitude: z.norm(),
            s_re: s.re,
            s_im: s.im.abs(),
        }
    }
}

/// The discrete-time verdict, as the report carries it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DiscreteCheck {
    /// Loop rate, Hz.
    pub rate_hz: f64,
    /// Transport delay the verdict is for, samples ([`DAEMON_DELAY_SAMPLES`]).
    pub delay_samples: usize,
    /// max |eig A| with that delay: below 1 the loop is stable.
    pub spectral_radius: f64,
    /// The same with no delay (the command applied at once).
    pub spectral_radius_no_delay: f64,
    /// The pole of largest |z| (with the delay): the slowest mode, or the unstable one.
    pub critical_pole: ZPole,
    /// True when both spectral radii are below 1.
    pub stable: bool,
}

/// One SISO discrete model's matrices.
struct Block {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: f64,
}

impl Block {
    fn from(ds: DiscreteSs) -> Block {
        let d = ds.d[(0, 0)];
        Block {
            a: ds.a,
            b: ds.b,
            c: ds.c,
            d,
        }
    }
    fn n(&self) -> usize {
        self.a.nrows()
    }
    fn tustin(g: &Tf, ts: f64) -> Result<Block, DesignError> {
        Ok(Block::from(c2d_tustin_ss(&Ss::from_tf(g)?, ts)?))
    }
}

impl DiscreteLoop {
    /// The loop of `design` at its rate with `delay_samples` of transport delay.
    pub fn new(design: &Design, delay_samples: usize) -> Result<DiscreteLoop, DesignError> {
        let ts = design.period_s();
        let q = Block::tustin(&design.q, ts)?;
        let qd = match &design.qd {
            Some(d) => Some(Block::tustin(&d.qd, ts)?),
            None => None,
        };
        let m = Block::tustin(&design.model, ts)?;
        let p = Block::from(c2d_zoh(&Ss::from_tf(&design.plant)?, ts)?);
        if p.d != 0.0 {
            return Err(DesignError::Parameter(
                "the plant in the loop must be strictly proper".into(),
            ));
        }
        let (nq, nd, nm, np) = (q.n(), qd.as_ref().map_or(0, Block::n), m.n(), p.n());
        let (oq, od, om, op, oz) = (0, nq, nq + nd, nq + nd + nm, nq + nd + nm + np);
        let n = oz + delay_samples;
        let qd0 = qd.as_ref().map_or(1.0, |b| b.d);
        let kappa = 1.0 - q.d * qd0 * m.d;
        if kappa.abs() <= 1e-12 || !kappa.is_finite() {
            return Err(DesignError::Parameter(
                "the discretised loop is ill-posed (1 - q0 qd0 m0 = 0): change lambda or the rate"
                    .into(),
            ));
        }
        // Every signal is a row over [x; r]: column n is the set point.
        let row = || DMatrix::<f64>::zeros(1, n + 1);
        let put = |r: &mut DMatrix<f64>, at: usize, c: &DMatrix<f64>, k: f64| {
            for j in 0..c.ncols() {
                r[(0, at + j)] += k * c[(0, j)];
            }
        };
        let mut y = row();
        put(&mut y, op, &p.c, 1.0);
        let mut u = row();
        put(&mut u, oq, &q.c, 1.0 / kappa);
        if let Some(b) = &qd {
            put(&mut u, od, &b.c, -q.d / kappa);
        }
        put(&mut u, om, &m.c, q.d * qd0 / kappa);
        u += &y * (-q.d * qd0 / kappa);
        u[(0, n)] += q.d / kappa;
        // dhat = y - (C_m x_m + m0 u); e = r - (C_d x_d + qd0 dhat).
        let mut dhat = &y - &u * m.d;
        put(&mut dhat, om, &m.c, -1.0);
        let mut e = &dhat * (-qd0);
        if let Some(b) = &qd {
            put(&mut e, od, &b.c, -1.0);
        }
        e[(0, n)] += 1.0;

        let mut big = DMatrix::<f64>::zeros(n, n + 1);
        let mut block = |at: usize, a: &DMatrix<f64>, b: &DMatrix<f64>, input: &DMatrix<f64>| {
            for i in 0..a.nrows() {
                for j in 0..a.ncols() {
                    big[(at + i, at + j)] += a[(i, j)];
                }
                for j in 0..=n {
                    big[(at + i, j)] += b[(i, 0)] * input[(0, j)];
                }
            }
        };
        block(oq, &q.a, &q.b, &e);
        if let Some(b) = &qd {
            block(od, &b.a, &b.b, &dhat);
        }
        block(om, &m.a, &m.b, &u);
        // The plant is driven by the oldest command in the delay line, or by u itself.
        let plant_input = if delay_samples == 0 {
            u.clone()
        } else {
            let mut r = row();
            r[(0, n - 1)] = 1.0;
            r
        };
        block(op, &p.a, &p.b, &plant_input);
        for k in 0..delay_samples {
            let src = if k == 0 {
                u.clone()
            } else {
                let mut r = row();
                r[(0, oz + k - 1)] = 1.0;
                r
            };
            for j in 0..=n {
                big[(oz + k, j)] += src[(0, j)];
            }
        }
        Ok(DiscreteLoop {
            a: big.columns(0, n).into_owned(),
            b_r: big.columns(n, 1).into_owned(),
            c_y: y.columns(0, n).into_owned(),
            ts_s: ts,
            delay_samples,
        })
    }

    /// Eigenvalues of the closed-loop matrix (z-plane poles), largest |z| first.
    pub fn poles(&self) -> Result<Vec<Complex64>, DesignError> {
        let n = self.a.nrows();
        let ds = DiscreteSs::new(
            self.a.clone(),
            DMatrix::zeros(n, 1),
            DMatrix::zeros(1, n),
            DMatrix::zeros(1, 1),
            self.ts_s,
        )?;
        let mut p = ds.poles();
        p.sort_by(|a, b| b.norm().total_cmp(&a.norm()).then(a.im.total_cmp(&b.im)));
        Ok(p)
    }

    /// max |z| over the poles.
    pub fn spectral_radius(&self) -> Result<f64, DesignError> {
        Ok(self.poles()?.first().map_or(0.0, |z| z.norm()))
    }
}

/// Checks the loop the daemon runs: with [`DAEMON_DELAY_SAMPLES`] of delay and with none
/// (the truth lies between), both must have every pole inside the unit circle.
pub fn check(design: &Design) -> Result<DiscreteCheck, DesignError> {
    let with = DiscreteLoop::new(design, DAEMON_DELAY_SAMPLES)?;
    let poles = with.poles()?;
    let rho = poles.first().map_or(0.0, |z| z.norm());
    let rho0 = DiscreteLoop::new(design, 0)?.spectral_radius()?;
    let critical = poles.first().copied().unwrap_or(Complex64::new(0.0, 0.0));
    Ok(DiscreteCheck {
        rate_hz: design.spec.rate_hz,
        delay_samples: DAEMON_DELAY_SAMPLES,
        spectral_radius: rho,
        spectral_radius_no_delay: rho0,
        critical_pole: ZPole::new(critical, with.ts_s),
        // NaN (a non-finite matrix) is not stable.
        stable: rho < 1.0 && rho0 < 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imc::simulate::{simulate, DisturbanceKind, Scenario};
    use crate::imc::spec::{DesignSpec, Preset, Structure};

    /// 1-DOF IMC of G = G_m = K/(tau s + 1) at `rate_hz`.
    fn first_order(k: f64, tau: f64, lambda: f64, rate_hz: f64) -> Design {
        let spec = DesignSpec {
            structure: Structure::OneDof,
            lambda,
            rate_hz,
            ..Preset::Thesis1dof.spec()
        };
        crate::imc::one_dof::first_order_design(k, tau, spec)
    }

    /// The closed-form characteristic polynomial of that loop. With a = exp(-T/tau) (ZOH
    /// plant K(1-a)/(z-a)), c = 2 tau/T and l = 2 lambda/T (Tustin: G_m = K(z+1)/((c+1)z -
    /// (c-1)), Q = ((c+1)z - (c-1))/(K((l+1)z - (l-1)))), the IMC law gives C = Q/(1 - Q G_m)
    /// = ((c+1)z - (c-1))/(K l (z-1)), and the state matrix's characteristic polynomial is
    /// ((c+1)z - (c-1)) [l (z-1)(z-a) z^d + (1-a)((c+1)z - (c-1))]: the Tustin model pole
    /// (c-1)/(c+1), cancelled by Q, plus the roots of the bracket.
    fn char_poly(tau: f64, lambda: f64, ts: f64, d: usize, z: Complex64) -> Complex64 {
        let a = (-ts / tau).exp();
        let (c, l) = (2.0 * tau / ts, 2.0 * lambda / ts);
        let lin = (c + 1.0) * z - (c - 1.0);
        lin * (l * (z - 1.0) * (z - a) * z.powi(d as i32) + (1.0 - a) * lin)
    }

    #[test]
    fn first_order_poles_match_the_closed_form() {
        for (tau, lambda, rate) in [(1.0, 0.5, 100.0), (2.0, 0.05, 10.0), (1.0, 0.001, 100.0)] {
            let ts = 1.0 / rate;
            let d = first_order(1.7, tau, lambda, rate);
            // No delay: the bracket is the quadratic
            // l z^2 + ((1-a)(c+1) - l(1+a)) z + (l a - (1-a)(c-1)).
            let a = (-ts / tau).exp();
            let (c, l) = (2.0 * tau / ts, 2.0 * lambda / ts);
            let (b1, b0) = (
                (1.0 - a) * (c + 1.0) - l * (1.0 + a),
                l * a - (1.0 - a) * (c - 1.0),
            );
            let disc = Complex64::new(b1 * b1 - 4.0 * l * b0, 0.0).sqrt();
            let want = [
                Complex64::new((c - 1.0) / (c + 1.0), 0.0),
                (-b1 + disc) / (2.0 * l),
                (-b1 - disc) / (2.0 * l),
            ];
            let got = DiscreteLoop::new(&d, 0).unwrap().poles().unwrap();
            assert_eq!(got.len(), 3);
            for w in want {
                let near = got
                    .iter()
                    .map(|g| (g - w).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    near < 1e-7 * (1.0 + w.norm()),
                    "tau {tau} lambda {lambda}: {w} not in {got:?}"
                );
            }
            // With one sample of delay: 4 poles, each a root of the closed form.
            let got = DiscreteLoop::new(&d, 1).unwrap().poles().unwrap();
            assert_eq!(got.len(), 4);
            for z in &got {
                let r = z.norm();
                // The sum of the magnitudes of the terms: the residual is relative to it.
                let lin = (c + 1.0) * r + (c - 1.0).abs();
                let scale = lin * (l * (r + 1.0) * (r + a) * r + (1.0 - a) * lin);
                assert!(
                    char_poly(tau, lambda, ts, 1, *z).norm() / scale < 1e-8,
                    "tau {tau} lambda {lambda}: {z} is no root"
                );
            }
        }
        // lambda = 1 ms at 100 Hz: the product of the quadratic's roots is far outside the
        // unit circle, so the loop that runs is unstable though the continuous one is not.
        let d = first_order(1.7, 1.0, 0.001, 100.0);
        assert!(!check(&d).unwrap().stable);
        assert!(crate::imc::validate::validate(&d).closed_loop_poles[0].re < 0.0);
        assert!(check(&first_order(1.7, 1.0, 0.5, 100.0)).unwrap().stable);
    }

    #[test]
    fn the_discrete_controller_amplifies_noise_as_the_continuous_one() {
        // Tustin maps the whole jw axis onto the unit circle, so the sup of |Q Q_D| over the
        // circle relative to z = 1 is the continuous figure the report judges by.
        for lambda_d in [1.5, 0.2] {
            let d = crate::imc::Design::new(&DesignSpec {
                lambda_d,
                ..Preset::Recommended.spec()
            })
            .unwrap();
            let ts = d.period_s();
            let tf = |g: &Tf| {
                c2d_tustin_ss(&Ss::from_tf(g).unwrap(), ts)
                    .unwrap()
                    .to_tf()
                    .unwrap()
            };
            let (q, qd) = (tf(&d.q), tf(&d.qd.as_ref().unwrap().qd));
            let h = |z: Complex64| (q.eval_z(z) * qd.eval_z(z)).norm();
            let h0 = h(Complex64::new(1.0, 0.0));
            let peak = (1..=200_000)
                .map(|k| {
                    h(Complex64::from_polar(
                        1.0,
                        std::f64::consts::PI * k as f64 / 200_000.0,
                    ))
                })
                .fold(0.0, f64::max);
            let rel = peak / h0;
            assert!(
                (rel - d.noise_amplification).abs() < 1e-3 * d.noise_amplification,
                "lambda_d {lambda_d}: discrete {rel} vs {}",
                d.noise_amplification
            );
        }
    }

    #[test]
    fn the_matrix_reproduces_the_simulation() {
        // The step response of x' = A x + B r, y = C x is the one simulate() gets from the
        // controller itself and the ZOH plant, with and without delay.
        for delay in [0, 1, 3] {
            let d = crate::imc::Design::new(&Preset::Recommended.spec()).unwrap();
            let lp = DiscreteLoop::new(&d, delay).unwrap();
            let sc = Scenario {
                duration_s: 5.0,
                disturbance: DisturbanceKind::None,
                delay_samples: delay,
                ..Scenario::default()
            };
            let (o, _) = simulate(&d, &sc).unwrap();
            let mut x = nalgebra::DVector::<f64>::zeros(lp.a.nrows());
            for k in 0..o.y.len() {
                let y = (&lp.c_y * &x)[0];
                assert!(
                    (y - o.y[k]).abs() < 1e-9,
                    "delay {delay} k {k}: {y} vs {}",
                    o.y[k]
                );
                x = &lp.a * &x + &lp.b_r * 1.0;
            }
        }
    }
}
