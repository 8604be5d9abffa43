//! Shaped set-point changes in the daemon (issue 11 item 5), on the rig of
//! `daemon_loop/harness.rs` (the control loop over the in-memory bus against eq 4.9 at 20 m/s)
//! with the shipped configuration, `systemd/imcd.toml`.
//!
//! The scenario: engaged and settled at V0 = 20 m/s, the driver changes the set speed by S
//! (up to +10 m/s, down to -5 m/s) and the run continues for [`AFTER_S`]. Down by 10 m/s is
//! not in the list: in the rig's deviation-form linear plant 10 m/s less needs a steady brake
//! of 10 / G(0) = 5.4 units = 54 %, above the shipped `brake_max_pct` of 50 %, so no profile
//! can hold it (the step profile then limit-cycles on the brake clamp).
//!
//! - *Commanded rate*: the controller's requested command (before the envelope), in throttle and
//!   brake percent by `[actuator]`, differenced over one period. The envelope's rate limits are
//!   inactive exactly when it stays within `[safety]`'s `throttle_rate_up/down_pct_s` and
//!   `brake_rate_up/down_pct_s`; the test also checks that the command sent equals the request.
//! - *Settled*: from the first tick at which the shaped reference (or, with the step profile,
//!   the set speed) sits on the new set speed, plus [`SETTLE_AFTER_REFERENCE_S`] = 15 s (ten
//!   times the design's lambda = lambda_d = 1.5 s: the shipped design's slowest closed-loop
//!   mode still leaves about 1 % of the step 10-15 s after the reference arrives, measured with
//!   either profile, which is convergence, not oscillation).
//! - *Residual oscillation*: the largest |speed - set speed| from then to the end of the run,
//!   as a percent of |S|.

#[allow(dead_code)] // the harness serves several test files
#[path = "daemon_loop/harness.rs"]
mod harness;

use harness::{Built, Rig, Tick, SHIPPED, V0_MPS};
use imcd::safety::State;

/// Length of the run after the set-speed change, s.
const AFTER_S: f64 = 60.0;
/// Settled: this long after the reference reached the set speed, s.
const SETTLE_AFTER_REFERENCE_S: f64 = 15.0;

/// What one set-speed change did.
#[derive(Debug)]
struct Figures {
    /// Worst requested rate as a fraction of the applicable limit (> 1: the limiter acts).
    worst_rate_ratio: f64,
    /// Ticks whose sent command differs from the request (the envelope shaped it).
    limited_ticks: usize,
    /// Residual oscillation after settling, % of the step.
    residual_pct: f64,
    /// Largest excursion past the set speed, % of the step (printed, not asserted).
    overshoot_pct: f64,
}

impl Figures {
    /// The figures as one line (`cargo test --test daemon_setpoint -- --nocapture`).
    fn print(&self, profile: &str, step_mps: f64) {
        eprintln!(
            "{profile} {step_mps:+} m/s: requested rate {:.3} x the limit, {} ticks limited, residual {:.3} %, overshoot {:.3} % of the step",
            self.worst_rate_ratio, self.limited_ticks, self.residual_pct, self.overshoot_pct
        );
    }
}

fn pct(b: &Built, effort: f64) -> (f64, f64) {
    let a = &b.cfg.actuator;
    if effort >= 0.0 {
        (effort * a.throttle_pct_per_unit, 0.0)
    } else {
        (0.0, -effort * a.brake_pct_per_unit)
    }
}

fn armed_engaged(b: &Built) -> Rig {
    let mut rig = Rig::new(b);
    rig.settle_plant_at(0.0);
    rig.run(20);
    let t = rig.press_engage(V0_MPS);
    assert_eq!(t.last().unwrap().out.safety.state, State::Active);
    rig.driver.request = 0.0;
    rig.run((10.0 * b.cfg.run_loop.rate_hz) as usize);
    rig
}

fn set_speed_change(b: &Built, step_mps: f64) -> Figures {
    let mut rig = armed_engaged(b);
    let target = V0_MPS + step_mps;
    let mut ticks: Vec<Tick> = rig.press_engage(target);
    ticks.extend(rig.run((AFTER_S * b.cfg.run_loop.rate_hz) as usize));
    assert!(
        ticks.iter().all(|t| t.out.safety.state == State::Active),
        "stays Active"
    );
    let s = &b.cfg.safety;
    let ts = b.period_s();
    let mut worst = 0.0_f64;
    let mut limited = 0;
    let mut prev = pct(b, ticks[0].out.requested_effort);
    for t in &ticks[1..] {
        let now = pct(b, t.out.requested_effort);
        let d_thr = (now.0 - prev.0) / ts;
        let d_brk = (now.1 - prev.1) / ts;
        let r_thr = if d_thr >= 0.0 {
            d_thr / s.throttle_rate_up_pct_s
        } else {
            -d_thr / s.throttle_rate_down_pct_s
        };
        let r_brk = if d_brk >= 0.0 {
            d_brk / s.brake_rate_up_pct_s
        } else {
            -d_brk / s.brake_rate_down_pct_s
        };
        worst = worst.max(r_thr).max(r_brk);
        // The bus quantum of THROTTLE_PCT / BRAKE_PCT is 0.01 %.
        if (t.cmd.throttle_pct - now.0).abs() > 0.011 || (t.cmd.brake_pct - now.1).abs() > 0.011 {
            limited += 1;
        }
        prev = now;
    }
    // The shaper's reference is internal; it reaches the set speed at the closed-form time
    // S/a + a/j (the unit tests of imc::setpoint check that), with the step profile at once.
    let sp = &b.cfg.setpoint;
    let reference_s = match sp.profile {
        imcd::imc::setpoint::Profile::Step => 0.0,
        imcd::imc::setpoint::Profile::Shaped => {
            let a = if step_mps > 0.0 {
                sp.accel_max_mps2
            } else {
                sp.decel_max_mps2
            };
            let size = step_mps.abs();
            let j = sp.jerk_max_mps3;
            if size >= a * a / j {
                size / a + a / j
            } else {
                2.0 * (size / j).sqrt()
            }
        }
    };
    let from = ((reference_s + SETTLE_AFTER_REFERENCE_S) / ts).ceil() as usize + 2;
    let residual = ticks[from.min(ticks.len())..]
        .iter()
        .map(|t| (t.speed_mps - target).abs())
        .fold(0.0, f64::max);
    Figures {
        worst_rate_ratio: worst,
        limited_ticks: limited,
        residual_pct: residual / step_mps.abs() * 100.0,
        overshoot_pct: ticks
            .iter()
            .map(|t| (t.speed_mps - target) * step_mps.signum())
            .fold(0.0, f64::max)
            / step_mps.abs()
            * 100.0,
    }
}

const STEPS_MPS: [f64; 5] = [1.0, 5.0, 10.0, -1.0, -5.0];

#[test]
fn shaped_changes_stay_inside_the_rate_limits_and_do_not_ring() {
    let b = Built::load(SHIPPED);
    assert_eq!(
        b.cfg.setpoint.profile,
        imcd::imc::setpoint::Profile::Shaped,
        "the shipped profile"
    );
    for s in STEPS_MPS {
        let f = set_speed_change(&b, s);
        f.print("shaped", s);
        assert!(
            f.worst_rate_ratio < 1.0,
            "{s:+} m/s: the requested rate reaches {:.2} x the envelope's limit",
            f.worst_rate_ratio
        );
        assert_eq!(
            f.limited_ticks, 0,
            "{s:+} m/s: the envelope shaped the command"
        );
        assert!(
            f.residual_pct < 1.0,
            "{s:+} m/s: residual oscillation {:.3} % of the step",
            f.residual_pct
        );
    }
}

#[test]
fn step_changes_hit_the_rate_limits() {
    let b = Built::load_with_env(SHIPPED, &[("IMCD_SETPOINT__PROFILE", "step")]);
    for s in STEPS_MPS {
        let f = set_speed_change(&b, s);
        f.print("step", s);
        assert!(
            f.worst_rate_ratio > 1.0 && f.limited_ticks > 0,
            "{s:+} m/s: the step profile should meet the envelope's rate limit: {f:?}"
        );
    }
}
