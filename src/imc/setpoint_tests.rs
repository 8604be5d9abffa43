use super::*;

const TS: f64 = 0.01;

fn cfg() -> SetpointConfig {
    SetpointConfig::default()
}

/// Steps from rest at `r0` to `target` until the reference sits on the target, returning the
/// samples (the first is `r0`, before any step).
fn run(s: &mut Shaper, target: f64, max_steps: usize) -> Vec<f64> {
    let mut out = vec![s.reference_mps()];
    for _ in 0..max_steps {
        out.push(s.step(target));
    }
    out
}

/// Continuous-time time to move S at accel limit a and jerk limit j from rest to rest.
fn closed_form_time(size: f64, a: f64, j: f64) -> f64 {
    if size >= a * a / j {
        size / a + a / j
    } else {
        2.0 * (size / j).sqrt()
    }
}

/// The first sample index at which the reference equals the target and stays there.
fn arrival_index(r: &[f64], target: f64) -> usize {
    let last_off = r
        .iter()
        .rposition(|&x| x != target)
        .expect("starts off target");
    last_off + 1
}

/// Checks the sampled profile against the limits: the mean rate over each period within
/// [-decel, accel], the mean jerk over each pair of periods within +-jerk (a sampled profile
/// with |r''| <= J has second differences of at most J T^2), with a rounding allowance.
fn assert_within_limits(r: &[f64], c: &SetpointConfig) {
    let tol = 1e-9;
    for w in r.windows(2) {
        let rate = (w[1] - w[0]) / TS;
        assert!(
            rate <= c.accel_max_mps2 + tol && rate >= -c.decel_max_mps2 - tol,
            "rate {rate} m/s^2 outside the limits"
        );
    }
    for w in r.windows(3) {
        let jerk = (w[2] - 2.0 * w[1] + w[0]) / (TS * TS);
        assert!(
            jerk.abs() <= c.jerk_max_mps3 * (1.0 + 1e-6) + 1e-6,
            "jerk {jerk} m/s^3 above the limit"
        );
    }
}

#[test]
fn large_step_takes_the_closed_form_time_and_lands_exactly() {
    let c = cfg();
    for size in [1.6, 5.0, 10.0] {
        // 1.6 = a^2/j: the boundary, where the hold shrinks to nothing.
        let mut s = Shaper::new(c, TS, 20.0);
        let target = 20.0 + size;
        let r = run(&mut s, target, 2000);
        let t_cf = closed_form_time(size, c.accel_max_mps2, c.jerk_max_mps3);
        assert!(
            (s.plan_duration_s() - t_cf).abs() < 1e-9,
            "{size}: plan {} s vs closed form {t_cf} s",
            s.plan_duration_s()
        );
        let k = arrival_index(&r, target);
        // The sample at or just after the planned end is the first on the target.
        assert_eq!(k, (t_cf / TS - 1e-9).ceil() as usize, "{size}");
        assert!(
            r.iter().all(|&x| x <= target),
            "{size}: never above the target"
        );
        assert_eq!(*r.last().unwrap(), target, "ends exactly on the target");
        assert_within_limits(&r, &c);
        // The acceleration limit is reached (a hold exists) for S > a^2/j.
        let peak_rate = r.windows(2).map(|w| (w[1] - w[0]) / TS).fold(0.0, f64::max);
        assert!(
            peak_rate > 0.99 * c.accel_max_mps2 - 0.01,
            "{size}: {peak_rate}"
        );
    }
}

#[test]
fn small_step_never_reaches_the_acceleration_limit() {
    let c = cfg();
    for size in [0.01, 0.5, 1.0] {
        let mut s = Shaper::new(c, TS, 10.0);
        let target = 10.0 + size;
        let r = run(&mut s, target, 2000);
        let t_cf = 2.0 * (size / c.jerk_max_mps3).sqrt();
        assert!((s.plan_duration_s() - t_cf).abs() < 1e-12, "{size}");
        // The peak rate of a triangle: sqrt(S j).
        let v_peak = (size * c.jerk_max_mps3).sqrt();
        let peak_rate = r.windows(2).map(|w| (w[1] - w[0]) / TS).fold(0.0, f64::max);
        assert!(peak_rate <= v_peak + 1e-9 && peak_rate < c.accel_max_mps2);
        assert!(r.iter().all(|&x| x <= target));
        assert_eq!(*r.last().unwrap(), target);
        assert_within_limits(&r, &c);
    }
}

#[test]
fn downward_step_uses_the_brake_side_limit() {
    let c = cfg();
    let size = 10.0;
    let mut s = Shaper::new(c, TS, 25.0);
    let r = run(&mut s, 15.0, 2000);
    let t_cf = closed_form_time(size, c.decel_max_mps2, c.jerk_max_mps3);
    assert!((s.plan_duration_s() - t_cf).abs() < 1e-9);
    assert!(r.iter().all(|&x| x >= 15.0), "never below the target");
    assert_eq!(*r.last().unwrap(), 15.0);
    assert_within_limits(&r, &c);
    let peak_decel = r.windows(2).map(|w| (w[0] - w[1]) / TS).fold(0.0, f64::max);
    assert!(peak_decel > 0.99 * c.decel_max_mps2, "{peak_decel}");
}

#[test]
fn reshape_mid_course_continues_from_the_current_state() {
    let c = cfg();
    let mut s = Shaper::new(c, TS, 20.0);
    let mut r = vec![s.reference_mps()];
    for _ in 0..150 {
        r.push(s.step(30.0));
    }
    assert!(s.rate_mps2() > 1.0, "accelerating when the target changes");
    // Further away: the rate carries on, no kink beyond the jerk limit.
    for _ in 0..1000 {
        r.push(s.step(35.0));
    }
    assert_eq!(*r.last().unwrap(), 35.0);
    assert!(r.iter().all(|&x| x <= 35.0));
    // Back down, starting at rest at 35.
    for _ in 0..1500 {
        r.push(s.step(22.0));
    }
    assert_eq!(*r.last().unwrap(), 22.0);
    assert_within_limits(&r, &c);
}

#[test]
fn reshape_to_a_target_too_close_to_stop_keeps_the_limits_and_returns() {
    let c = cfg();
    let mut s = Shaper::new(c, TS, 20.0);
    let mut r = vec![s.reference_mps()];
    for _ in 0..150 {
        r.push(s.step(30.0));
    }
    let (r_now, v_now) = (s.reference_mps(), s.rate_mps2());
    let target = r_now + 0.1;
    for _ in 0..1000 {
        r.push(s.step(target));
    }
    assert_eq!(*r.last().unwrap(), target);
    assert_within_limits(&r, &c);
    let peak = r.iter().cloned().fold(f64::MIN, f64::max);
    let bound = r_now + v_now * v_now / (2.0 * c.jerk_max_mps3);
    assert!(peak > target && peak <= bound + 1e-9, "{peak} vs {bound}");
}

#[test]
fn no_change_stays_put_and_reset_rests() {
    let c = cfg();
    let mut s = Shaper::new(c, TS, 12.5);
    for _ in 0..10 {
        assert_eq!(s.step(12.5), 12.5);
        assert_eq!(s.step(f64::NAN), 12.5, "a non-finite target is ignored");
    }
    s.step(20.0);
    s.reset(7.0);
    assert_eq!((s.reference_mps(), s.rate_mps2()), (7.0, 0.0));
    assert_eq!(s.step(7.0), 7.0);
}

#[test]
fn validate_names_the_bad_key() {
    let mut c = cfg();
    assert!(c.validate().is_ok());
    c.jerk_max_mps3 = 0.0;
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("setpoint.jerk_max_mps3"), "{e}");
    c = cfg();
    c.decel_max_mps2 = f64::NAN;
    assert!(c.validate().unwrap_err().to_string().contains("decel_max"));
}
