//! Shaped set-point changes: a set-speed change becomes a reference trajectory r(t) limited in
//! acceleration and jerk, fed to Q in place of the raw step.
//!
//! Why: a step in the set speed makes Q's command jump, so the envelope's rate limits clamp it
//! on every large change, and that clamping excites eq 4.9's lightly damped pair through the
//! set-point path. A reference whose acceleration and jerk are bounded asks for a command that
//! changes slowly enough for the rate limits never to act in normal driving.
//!
//! The reference is a double integrator: its rate r' (the reference acceleration, m/s^2) is
//! bounded by `[-decel_max, accel_max]` and its second derivative r'' (the jerk, m/s^3) by
//! `+-jerk_max`. From any state (r, r') to a new target the time-optimal profile is bang-coast-
//! bang in the jerk: ramp r' to a peak (or to the acceleration limit, then hold it), ramp it back
//! to zero, arriving at the target with r' = 0. It is planned in continuous time as constant-jerk
//! segments and sampled at the loop rate, so each sample lies on a profile that keeps the limits
//! exactly, and once the planned time has elapsed the reference *is* the target (assigned, not
//! integrated). The default limits follow ISO 15622 / ISO 22179 comfort practice (about 2 m/s^2
//! and 2.5 m/s^3 accelerating, 3.5 m/s^2 braking); they are that practice's usual figures, not
//! the standards' text.
//!
//! When a reshape asks for a target closer than the reference can stop at its jerk limit (the
//! driver lowers a set speed that is being approached at speed), the limits win: the reference
//! brakes its rate to zero at the jerk limit, passing the new target by at most r'^2 / (2
//! jerk_max), and comes back. Every other change ends on the target without overshoot.

use serde::{Deserialize, Serialize};

use super::DesignError;

/// How a set-speed change reaches the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// Through the acceleration- and jerk-limited [`Shaper`].
    Shaped,
    /// As a step (the reference is the set speed itself).
    Step,
}

impl std::fmt::Display for Profile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Profile::Shaped => "shaped",
            Profile::Step => "step",
        })
    }
}

/// `[setpoint]`: the profile and its limits (all magnitudes, positive).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SetpointConfig {
    /// `shaped` (default) or `step`.
    pub profile: Profile,
    /// Largest reference acceleration, m/s^2 (comfort practice: 2.0).
    pub accel_max_mps2: f64,
    /// Largest reference deceleration, as a positive number, m/s^2 (comfort practice: 3.5).
    pub decel_max_mps2: f64,
    /// Largest reference jerk, both signs, m/s^3 (comfort practice: 2.5).
    pub jerk_max_mps3: f64,
}

impl Default for SetpointConfig {
    fn default() -> Self {
        SetpointConfig {
            profile: Profile::Shaped,
            accel_max_mps2: 2.0,
            decel_max_mps2: 3.5,
            jerk_max_mps3: 2.5,
        }
    }
}

impl SetpointConfig {
    /// Refuses a limit that is not a positive finite number, naming the key.
    pub fn validate(&self) -> Result<(), DesignError> {
        for (key, v) in [
            ("accel_max_mps2", self.accel_max_mps2),
            ("decel_max_mps2", self.decel_max_mps2),
            ("jerk_max_mps3", self.jerk_max_mps3),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1e3) {
                return Err(DesignError::Parameter(format!(
                    "setpoint.{key} must be in (0, 1000], got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// One constant-jerk piece of a planned profile.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    /// Start time from the plan's origin, s.
    t0: f64,
    /// Reference at the start, m/s.
    r0: f64,
    /// Reference rate at the start, m/s^2.
    v0: f64,
    /// Jerk over the piece, m/s^3.
    jerk: f64,
}

/// At most this many pieces: an optional braking piece, then ramp up, hold, ramp down.
const MAX_SEGMENTS: usize = 4;

/// The shaper's state: the plan from the last reshape and the time elapsed along it.
/// Stepped once per loop period; never allocates.
#[derive(Clone, Debug)]
pub struct Shaper {
    cfg: SetpointConfig,
    period_s: f64,
    target: f64,
    segments: [Segment; MAX_SEGMENTS],
    n_segments: usize,
    /// The plan ends here (s from its origin): from then on r = target, r' = 0.
    t_end: f64,
    /// Steps taken along the plan (time = k * period, so no drift accumulates).
    k: u64,
    r: f64,
    v: f64,
}

impl Shaper {
    /// A shaper at rest at `r0_mps`, stepped every `period_s`. `cfg` must have passed
    /// [`SetpointConfig::validate`]; `profile` is ignored here (a step profile needs no shaper).
    pub fn new(cfg: SetpointConfig, period_s: f64, r0_mps: f64) -> Shaper {
        let mut s = Shaper {
            cfg,
            period_s,
            target: r0_mps,
            segments: [Segment {
                t0: 0.0,
                r0: 0.0,
                v0: 0.0,
                jerk: 0.0,
            }; MAX_SEGMENTS],
            n_segments: 0,
            t_end: 0.0,
            k: 0,
            r: r0_mps,
            v: 0.0,
        };
        s.reset(r0_mps);
        s
    }

    /// Puts the reference at rest at `r_mps` (on engage).
    pub fn reset(&mut self, r_mps: f64) {
        self.r = r_mps;
        self.v = 0.0;
        self.target = r_mps;
        self.n_segments = 0;
        self.t_end = 0.0;
        self.k = 0;
    }

    /// The reference now, m/s.
    pub fn reference_mps(&self) -> f64 {
        self.r
    }

    /// The reference's rate now, m/s^2.
    pub fn rate_mps2(&self) -> f64 {
        self.v
    }

    /// The target being approached, m/s.
    pub fn target_mps(&self) -> f64 {
        self.target
    }

    /// Time the current plan takes from its origin to the target, s.
    pub fn plan_duration_s(&self) -> f64 {
        self.t_end
    }

    /// Advances one period toward `target_mps` (reshaping from the current reference state when
    /// the target changed) and returns the new reference, m/s. A non-finite target is ignored.
    pub fn step(&mut self, target_mps: f64) -> f64 {
        if target_mps.is_finite() && target_mps != self.target {
            self.replan(target_mps);
        }
        self.k += 1;
        let t = self.k as f64 * self.period_s;
        let (r, v) = self.eval(t);
        self.r = r;
        self.v = v;
        self.r
    }

    /// The profile's (r, r') at `t` s from the plan's origin: exactly the target at and after the
    /// plan's end.
    fn eval(&self, t: f64) -> (f64, f64) {
        if t >= self.t_end || self.n_segments == 0 {
            return (self.target, 0.0);
        }
        let seg = self.segments[..self.n_segments]
            .iter()
            .rev()
            .find(|s| t >= s.t0)
            .unwrap_or(&self.segments[0]);
        let tau = t - seg.t0;
        (
            seg.r0 + seg.v0 * tau + 0.5 * seg.jerk * tau * tau,
            seg.v0 + seg.jerk * tau,
        )
    }

    fn replan(&mut self, target: f64) {
        self.target = target;
        self.k = 0;
        self.n_segments = 0;
        let j = self.cfg.jerk_max_mps3;
        let (mut r, mut v, mut t) = (self.r, self.v, 0.0);
        // Moving toward the target too fast to stop on it at the jerk limit (or already past
        // with rate still outward): brake the rate to zero first.
        let e = target - r;
        if v != 0.0 && (e == 0.0 || v.signum() == e.signum()) && v * v / (2.0 * j) > e.abs() {
            let jerk = -v.signum() * j;
            let d = v.abs() / j;
            self.push(t, r, v, jerk);
            r += v * d + 0.5 * jerk * d * d;
            v = 0.0;
            t += d;
        }
        let e = target - r;
        if e == 0.0 && v == 0.0 {
            self.t_end = t;
            return;
        }
        // Normalise to a move in the positive direction.
        let s = if e > 0.0 || (e == 0.0 && v < 0.0) {
            1.0
        } else {
            -1.0
        };
        let (dist, v0) = (e * s, v * s);
        let vmax = if s > 0.0 {
            self.cfg.accel_max_mps2
        } else {
            self.cfg.decel_max_mps2
        };
        // Peak rate without a hold: dist = (vp^2 - v0^2)/(2j) + vp^2/(2j). The braking piece
        // above guarantees v0^2/(2j) <= dist, so vp >= v0 and the square root is real.
        let vp_free = (j * dist + 0.5 * v0 * v0).max(0.0).sqrt();
        let vp = vp_free.min(vmax);
        let d1 = (vp - v0).abs() / j;
        let j1 = if vp >= v0 { j } else { -j };
        let x1 = v0 * d1 + 0.5 * j1 * d1 * d1;
        let x3 = vp * vp / (2.0 * j);
        let hold = if vp < vp_free {
            ((dist - x1 - x3) / vp).max(0.0)
        } else {
            0.0
        };
        let d3 = vp / j;
        let push_norm = |me: &mut Shaper, t0: f64, x0: f64, w0: f64, jerk: f64| {
            me.push(t0, r + s * x0, s * w0, s * jerk);
        };
        push_norm(self, t, 0.0, v0, j1);
        let (mut tn, mut xn) = (t + d1, x1);
        if hold > 0.0 {
            push_norm(self, tn, xn, vp, 0.0);
            tn += hold;
            xn += vp * hold;
        }
        push_norm(self, tn, xn, vp, -j);
        self.t_end = tn + d3;
    }

    fn push(&mut self, t0: f64, r0: f64, v0: f64, jerk: f64) {
        // MAX_SEGMENTS covers the longest plan (brake, up, hold, down).
        if self.n_segments < MAX_SEGMENTS {
            self.segments[self.n_segments] = Segment { t0, r0, v0, jerk };
            self.n_segments += 1;
        }
    }
}

#[cfg(test)]
#[path = "setpoint_tests.rs"]
mod tests;
