//! Invariants of the safety envelope, checked exhaustively over every combination of the
//! boolean inputs (and a set of numeric anomalies) from many starting states, and over random
//! input sequences with proptest. The checker recomputes every rule from the config and the
//! inputs alone; it never calls the envelope's own helpers. Besides the invariants (exclusive,
//! bounded, rate-limited, safe in time) it holds the envelope to its documented behaviour
//! exactly: each fault bit, the latched bits, the set speed, the cause of every transition and
//! refusal, the traction drive factor (`traction.rs`'s law) and the command it shapes.

use imcd::safety::{
    BusHealth, Cause, Command, Envelope, EnvelopeConfig, FaultBits, InputValidity, Inputs, Output,
    Request, State,
};
use proptest::prelude::*;

const EPS: f64 = 1e-9;

/// Tracks what one envelope was told and did, and checks each new output against it.
#[derive(Debug, Clone)]
struct Checker {
    cfg: EnvelopeConfig,
    prev_state: State,
    prev_cmd: Command,
    prev_engage_present: bool,
    /// Ticks since the state last left Active (0 on that tick), counted while not Active;
    /// None if never Active since start. Restarts on every exit.
    since_left_active: Option<u32>,
    /// Traction drive factor in [0, 1], by the law of `src/safety/traction.rs`'s doc.
    drive_factor: f64,
    /// Every fault bit seen since entering Fault; empty outside Fault.
    latched: FaultBits,
    /// The set speed of the last accepted engage request while Active; None outside Active.
    set_speed_mps: Option<f64>,
    ticks: u64,
}

/// The fault bits the doc (`src/safety/mod.rs`, `faults.rs`) assigns to one tick's inputs.
fn expected_faults(cfg: &EnvelopeConfig, i: &Inputs) -> FaultBits {
    let v = i.validity;
    let speed_ok = i.measured_speed_mps.is_finite()
        && i.measured_speed_mps >= cfg.speed_min_mps
        && i.measured_speed_mps <= cfg.speed_max_mps;
    let set_speed_ok = i.engage_request.is_none_or(f64::is_finite);
    let request_ok = i.requested.throttle_pct.is_finite() && i.requested.brake_pct.is_finite();
    [
        (v.stale, FaultBits::STALE_INPUT),
        (v.bad_crc, FaultBits::CRC),
        (v.bad_counter, FaultBits::COUNTER),
        (i.bus == BusHealth::BusOff, FaultBits::BUS_OFF),
        (i.bus == BusHealth::Down, FaultBits::BUS_DOWN),
        (!i.loop_healthy, FaultBits::LOOP_OVERRUN),
        (i.foreign_sender, FaultBits::FOREIGN_SENDER),
        (!i.config_ok, FaultBits::CONFIG),
        (!i.send_ok, FaultBits::SEND_FAILED),
        (
            v.out_of_range || !speed_ok || !i.slip_ratio.is_finite() || !set_speed_ok,
            FaultBits::RANGE,
        ),
        (!request_ok, FaultBits::CONTROLLER),
    ]
    .into_iter()
    .filter(|(on, _)| *on)
    .fold(FaultBits::EMPTY, |acc, (_, bit)| acc | bit)
}

/// Moves `from` toward `to` by at most `up` (rising) or `down` (falling), landing on `to`.
fn toward(from: f64, to: f64, up: f64, down: f64) -> f64 {
    if to > from {
        to.min(from + up)
    } else {
        to.max(from - down)
    }
}

/// Everything healthy, as the envelope's doc defines it, recomputed here.
fn healthy(cfg: &EnvelopeConfig, i: &Inputs) -> bool {
    let v = i.validity;
    !(v.stale || v.bad_crc || v.bad_counter || v.out_of_range)
        && i.bus == BusHealth::Ok
        && i.loop_healthy
        && !i.foreign_sender
        && i.config_ok
        && i.send_ok
        && i.measured_speed_mps.is_finite()
        && i.measured_speed_mps >= cfg.speed_min_mps
        && i.measured_speed_mps <= cfg.speed_max_mps
        && !any_non_finite(i)
}

fn any_non_finite(i: &Inputs) -> bool {
    !(i.measured_speed_mps.is_finite()
        && i.slip_ratio.is_finite()
        && i.requested.throttle_pct.is_finite()
        && i.requested.brake_pct.is_finite()
        && i.engage_request.is_none_or(f64::is_finite))
}

fn clamp(x: f64, max: f64) -> f64 {
    if x.is_finite() {
        x.max(0.0).min(max)
    } else {
        0.0
    }
}

impl Checker {
    fn new(cfg: EnvelopeConfig) -> Self {
        Self {
            cfg,
            prev_state: State::Off,
            prev_cmd: Command {
                throttle_pct: 0.0,
                brake_pct: cfg.safe_brake_pct,
                active: false,
            },
            prev_engage_present: false,
            since_left_active: None,
            drive_factor: 1.0,
            latched: FaultBits::EMPTY,
            set_speed_mps: None,
            ticks: 0,
        }
    }

    fn safe(&self) -> Command {
        Command {
            throttle_pct: 0.0,
            brake_pct: self.cfg.safe_brake_pct,
            active: false,
        }
    }

    /// Checks `out`, the envelope's answer to `i`, then remembers it.
    fn check(&mut self, i: &Inputs, out: &Output) {
        let cfg = self.cfg;
        let (prev, c) = (self.prev_cmd, out.command);
        let ctx = || {
            format!(
                "tick {} prev {prev:?} {:?}\n{i:?}\n{out:?}",
                self.ticks, self.prev_state
            )
        };
        let healthy = healthy(&cfg, i);
        let faults = expected_faults(&cfg, i);
        assert_eq!(
            faults.is_empty(),
            healthy,
            "the checker's rules disagree: {}",
            ctx()
        );
        let fresh = i.engage_request.is_some() && !self.prev_engage_present;
        let set_ok = i
            .engage_request
            .is_some_and(|s| (0.0..=cfg.speed_max_mps).contains(&s));
        let accept = fresh && healthy && !i.brake_pedal && !i.cancel_request && set_ok;
        let was_active = self.prev_state == State::Active;
        let is_active = out.state == State::Active;

        // (a) exclusive, (b) finite and within range.
        assert!(
            c.throttle_pct.is_finite() && c.brake_pct.is_finite(),
            "{}",
            ctx()
        );
        assert!(
            !(c.throttle_pct > 0.0 && c.brake_pct > 0.0),
            "both non-zero: {}",
            ctx()
        );
        assert!(
            (0.0..=cfg.throttle_max_pct).contains(&c.throttle_pct),
            "{}",
            ctx()
        );
        assert!(
            (0.0..=cfg.brake_max_pct).contains(&c.brake_pct),
            "{}",
            ctx()
        );
        assert_eq!(c.active, is_active, "{}", ctx());
        assert_eq!(
            out.applied,
            Request {
                throttle_pct: c.throttle_pct,
                brake_pct: c.brake_pct
            }
        );

        // Supervisor: (f) entering Active needs a fresh, healthy, accepted request; and it
        // does engage then (from any other state). Faults, pedal and cancel never leave it Active.
        if !was_active {
            assert_eq!(is_active, accept, "engage rule: {}", ctx());
        } else if !healthy {
            assert_eq!(out.state, State::Fault, "{}", ctx());
        } else if i.brake_pedal || i.cancel_request {
            assert_eq!(out.state, State::Standby, "{}", ctx());
        } else {
            assert!(is_active, "{}", ctx());
        }
        if !healthy && self.prev_state != State::Off {
            assert_eq!(out.state, State::Fault, "{}", ctx());
        }
        if self.prev_state == State::Off && !is_active {
            let expected = if i.foreign_sender {
                State::Fault
            } else if healthy {
                State::Standby
            } else {
                State::Off
            };
            assert_eq!(out.state, expected, "{}", ctx());
        }
        if self.prev_state == State::Fault && !accept {
            assert_eq!(out.state, State::Fault, "fault is latched: {}", ctx());
        }
        assert_eq!(out.engaged_now, is_active && !was_active, "{}", ctx());
        match out.event {
            Some(t) => {
                assert_eq!((t.from, t.to), (self.prev_state, out.state), "{}", ctx());
                assert_ne!(t.from, t.to, "{}", ctx());
                // The cause column of the state table.
                let cause = match (t.from, t.to) {
                    (_, State::Fault) => Cause::Faults(faults),
                    (_, State::Active) => Cause::Engage,
                    (State::Off, State::Standby) => Cause::Armed,
                    (State::Active, State::Standby) if i.brake_pedal => Cause::BrakePedal,
                    (State::Active, State::Standby) => Cause::Cancel,
                    (from, to) => panic!("no row {from:?} -> {to:?}: {}", ctx()),
                };
                assert_eq!(t.cause, cause, "{}", ctx());
            }
            None => assert_eq!(out.state, self.prev_state, "{}", ctx()),
        }
        // A refusal names the first failing check, in the documented order.
        let refused = if !fresh || accept {
            None
        } else if !faults.is_empty() {
            Some(Cause::Faults(faults))
        } else if i.brake_pedal {
            Some(Cause::BrakePedal)
        } else if i.cancel_request {
            Some(Cause::Cancel)
        } else {
            Some(Cause::InvalidSetSpeed)
        };
        assert_eq!(out.refused, refused, "{}", ctx());
        // Latched: every fault bit since entering Fault; nothing outside it.
        self.latched = if out.state == State::Fault {
            self.latched | faults
        } else {
            FaultBits::EMPTY
        };
        assert_eq!(out.latched_faults, self.latched, "latched bits: {}", ctx());
        assert_eq!(
            out.state == State::Fault,
            !out.latched_faults.is_empty(),
            "{}",
            ctx()
        );
        // Set speed: latched from the accepted request, changed only by another accepted one.
        self.set_speed_mps = match (is_active, accept) {
            (true, true) => i.engage_request,
            (true, false) => self.set_speed_mps,
            (false, _) => None,
        };
        assert_eq!(
            out.set_speed_mps,
            self.set_speed_mps,
            "set speed: {}",
            ctx()
        );
        assert_eq!(out.set_speed_mps.is_some(), is_active, "{}", ctx());
        let pedal = if i.brake_pedal {
            FaultBits::BRAKE_PEDAL
        } else {
            FaultBits::EMPTY
        };
        assert_eq!(out.fault_bits, faults | pedal, "fault bits: {}", ctx());
        // (g) anything non-finite: safe side.
        if any_non_finite(i) {
            assert!(!is_active && c.throttle_pct == 0.0, "{}", ctx());
        }
        let r = out.traction_reduction_pct;
        assert!((0.0..=100.0).contains(&r), "{}", ctx());
        // Traction control, every tick whatever the state (the law in traction.rs's doc).
        let s = i.slip_ratio;
        self.drive_factor = if !s.is_finite() {
            0.0
        } else if s > cfg.slip_threshold {
            let wanted = 1.0 - cfg.slip_gain * (s - cfg.slip_threshold);
            self.drive_factor.min(wanted.clamp(0.0, 1.0))
        } else {
            (self.drive_factor + cfg.traction_recovery_pct_s / 100.0 * cfg.period_s).min(1.0)
        };
        let spinning = !s.is_finite() || s > cfg.slip_threshold;
        let cutting = spinning && self.drive_factor < 1.0;
        assert!(
            (r - 100.0 * (1.0 - self.drive_factor)).abs() <= 1e-9,
            "traction reduction, drive factor {}: {}",
            self.drive_factor,
            ctx()
        );

        if is_active && !was_active {
            // Engage tick: hold the released command, throttle 0.
            assert_eq!(
                (c.throttle_pct, c.brake_pct),
                (0.0, prev.brake_pct),
                "{}",
                ctx()
            );
        } else if is_active {
            // (c) rate limits; the only faster fall is a traction cut while spinning.
            let tu = cfg.throttle_rate_up_pct_s * cfg.period_s;
            let td = cfg.throttle_rate_down_pct_s * cfg.period_s;
            let bu = cfg.brake_rate_up_pct_s * cfg.period_s;
            let bd = cfg.brake_rate_down_pct_s * cfg.period_s;
            assert!(
                c.throttle_pct - prev.throttle_pct <= tu + EPS,
                "throttle up: {}",
                ctx()
            );
            assert!(
                prev.throttle_pct - c.throttle_pct <= td + EPS || cutting,
                "throttle down: {}",
                ctx()
            );
            assert!(
                c.brake_pct - prev.brake_pct <= bu + EPS,
                "brake up: {}",
                ctx()
            );
            assert!(
                prev.brake_pct - c.brake_pct <= bd + EPS,
                "brake down: {}",
                ctx()
            );
            // No overlap: one actuator must be at zero before the other rises.
            if prev.throttle_pct > 0.0 {
                assert_eq!(c.brake_pct, 0.0, "{}", ctx());
            }
            if prev.brake_pct > 0.0 {
                assert_eq!(c.throttle_pct, 0.0, "{}", ctx());
            }
            // Never past what was asked (beyond the previous value); brake wins.
            let (rt, rb) = (
                clamp(i.requested.throttle_pct, cfg.throttle_max_pct),
                clamp(i.requested.brake_pct, cfg.brake_max_pct),
            );
            let rt = if rb > 0.0 { 0.0 } else { rt };
            assert!(
                c.throttle_pct <= prev.throttle_pct.max(rt) + EPS,
                "{}",
                ctx()
            );
            assert!(c.brake_pct <= prev.brake_pct.max(rb) + EPS, "{}", ctx());
            // Exactly the documented shaping: the owner ramps toward its goal at its rate; the
            // throttle goal is scaled by the drive factor and reached at once while cutting.
            let goal_t = rt * self.drive_factor;
            let brake_owns = prev.brake_pct > 0.0 || (prev.throttle_pct == 0.0 && rb > 0.0);
            let (want_t, want_b) = if brake_owns {
                (0.0, toward(prev.brake_pct, rb, bu, bd))
            } else if cutting && goal_t < prev.throttle_pct {
                (goal_t, 0.0)
            } else {
                (toward(prev.throttle_pct, goal_t, tu, td), 0.0)
            };
            assert!(
                (c.throttle_pct - want_t).abs() <= EPS && (c.brake_pct - want_b).abs() <= EPS,
                "shaped command, wanted ({want_t}, {want_b}) at drive factor {}: {}",
                self.drive_factor,
                ctx()
            );
        } else {
            // (d) outside Active: throttle 0, brake monotone toward the safe brake, and (e) the
            // whole safe command within fault_periods ticks of leaving Active.
            let safe = self.safe();
            assert_eq!(c.throttle_pct, 0.0, "{}", ctx());
            let (lo, hi) = if prev.brake_pct <= safe.brake_pct {
                (prev.brake_pct, safe.brake_pct)
            } else {
                (safe.brake_pct, prev.brake_pct)
            };
            assert!(
                c.brake_pct >= lo - EPS && c.brake_pct <= hi + EPS,
                "{}",
                ctx()
            );
            let since = if was_active {
                Some(0)
            } else {
                self.since_left_active.map(|n| n.saturating_add(1))
            };
            let deadline = since.is_none_or(|n| n + 1 >= cfg.fault_periods);
            if i.brake_pedal || deadline {
                assert_eq!(c, safe, "not safe in time (since {since:?}): {}", ctx());
            }
            // Exactly linear over the ticks left, never slower than the brake rates.
            let left = since.map_or(0, |n| cfg.fault_periods.saturating_sub(n));
            let want_b = if i.brake_pedal || left <= 1 {
                safe.brake_pct
            } else {
                let linear = (safe.brake_pct - prev.brake_pct).abs() / f64::from(left);
                let (bu, bd) = (
                    cfg.brake_rate_up_pct_s * cfg.period_s,
                    cfg.brake_rate_down_pct_s * cfg.period_s,
                );
                toward(
                    prev.brake_pct,
                    safe.brake_pct,
                    linear.max(bu),
                    linear.max(bd),
                )
            };
            assert!(
                (c.brake_pct - want_b).abs() <= EPS,
                "release, wanted brake {want_b} ({left} ticks left): {}",
                ctx()
            );
            self.since_left_active = since;
        }

        self.prev_state = out.state;
        self.prev_cmd = c;
        self.prev_engage_present = i.engage_request.is_some();
        self.ticks += 1;
    }
}

/// An envelope and its checker, stepped together.
#[derive(Debug, Clone)]
struct Rig {
    env: Envelope,
    chk: Checker,
}

impl Rig {
    fn new(cfg: EnvelopeConfig) -> Self {
        Self {
            env: Envelope::new(cfg).expect("valid config"),
            chk: Checker::new(cfg),
        }
    }

    fn step(&mut self, i: &Inputs) -> Output {
        let out = self.env.step(i);
        self.chk.check(i, &out);
        out
    }

    fn run(&mut self, i: Inputs, n: usize) -> Output {
        let mut out = self.step(&i);
        for _ in 1..n {
            out = self.step(&i);
        }
        out
    }
}

const OK: Inputs = Inputs::nominal();

fn wanting(throttle_pct: f64, brake_pct: f64) -> Inputs {
    Inputs {
        requested: Request {
            throttle_pct,
            brake_pct,
        },
        ..OK
    }
}

fn engage() -> Inputs {
    Inputs {
        engage_request: Some(20.0),
        ..OK
    }
}

/// Starting states worth testing from, each reached through the public API.
fn starts(cfg: EnvelopeConfig) -> Vec<(&'static str, Rig)> {
    let mut v = Vec::new();
    let fresh = Rig::new(cfg);
    v.push(("off", fresh.clone()));
    let mut r = fresh.clone();
    r.step(&OK);
    v.push(("standby", r.clone()));
    r.step(&engage());
    v.push(("active, just engaged", r.clone()));
    let mut t = r.clone();
    assert_eq!(t.run(wanting(40.0, 0.0), 1000).command.throttle_pct, 40.0);
    v.push(("active, throttle 40", t.clone()));
    let mut tc = t.clone();
    tc.step(&Inputs {
        slip_ratio: 0.25,
        ..wanting(40.0, 0.0)
    });
    v.push(("active, traction cutting", tc.clone()));
    tc.run(wanting(40.0, 0.0), 20);
    v.push(("active, traction recovering", tc));
    let mut b = r.clone();
    let braking = b.run(wanting(0.0, 30.0), 1000);
    assert_eq!(braking.command.brake_pct, 30.0_f64.min(cfg.brake_max_pct));
    v.push(("active, brake 30", b.clone()));
    let mut f = b.clone();
    f.step(&Inputs {
        validity: InputValidity {
            stale: true,
            ..InputValidity::OK
        },
        ..OK
    });
    v.push(("fault, releasing brake", f.clone()));
    f.run(OK, 10);
    v.push(("fault, released", f));
    let mut s = b.clone();
    s.step(&Inputs {
        cancel_request: true,
        ..OK
    });
    v.push(("standby, releasing brake", s));
    let mut held = r.clone();
    held.step(&wanting(10.0, 0.0));
    held.step(&Inputs {
        brake_pedal: true,
        engage_request: Some(20.0),
        ..OK
    });
    v.push(("standby after pedal, engage held", held));
    v
}

/// Numeric anomalies tried against every boolean combination.
#[derive(Debug, Clone, Copy)]
enum Numeric {
    Normal,
    SpeedHigh,
    SpeedNan,
    SlipNan,
    SlipInf,
    SetSpeedNan,
    SetSpeedTooHigh,
    ThrottleNan,
    BrakeInf,
}

const NUMERICS: [Numeric; 9] = [
    Numeric::Normal,
    Numeric::SpeedHigh,
    Numeric::SpeedNan,
    Numeric::SlipNan,
    Numeric::SlipInf,
    Numeric::SetSpeedNan,
    Numeric::SetSpeedTooHigh,
    Numeric::ThrottleNan,
    Numeric::BrakeInf,
];

/// The inputs for boolean combination `bits` (11 bits), `bus`, an anomaly, a request and a slip.
fn combo(bits: u32, bus: BusHealth, num: Numeric, req: (f64, f64), slip: f64) -> Inputs {
    let b = |k: u32| bits & (1 << k) != 0;
    let mut i = Inputs {
        engage_request: b(0).then_some(20.0),
        cancel_request: b(1),
        brake_pedal: b(2),
        validity: InputValidity {
            stale: b(3),
            bad_crc: b(4),
            bad_counter: b(5),
            out_of_range: b(6),
        },
        bus,
        loop_healthy: !b(7),
        foreign_sender: b(8),
        config_ok: !b(9),
        send_ok: !b(10),
        slip_ratio: slip,
        measured_speed_mps: 15.0,
        requested: Request {
            throttle_pct: req.0,
            brake_pct: req.1,
        },
    };
    match num {
        Numeric::Normal => {}
        Numeric::SpeedHigh => i.measured_speed_mps = 1e3,
        Numeric::SpeedNan => i.measured_speed_mps = f64::NAN,
        Numeric::SlipNan => i.slip_ratio = f64::NAN,
        Numeric::SlipInf => i.slip_ratio = f64::INFINITY,
        Numeric::SetSpeedNan => i.engage_request = Some(f64::NAN),
        Numeric::SetSpeedTooHigh => i.engage_request = Some(1e3),
        Numeric::ThrottleNan => i.requested.throttle_pct = f64::NAN,
        Numeric::BrakeInf => i.requested.brake_pct = f64::INFINITY,
    }
    i
}

/// Every combination of the 10 booleans x 3 bus states x 9 anomalies x 4 requests x 2 slips,
/// from every starting state, each held for fault_periods + 1 ticks (so a held engage request
/// is also checked, and the release deadline is reached).
fn exhaustive(cfg: EnvelopeConfig) -> u64 {
    let requests = [(0.0, 0.0), (60.0, 0.0), (0.0, 30.0), (50.0, 20.0)];
    let hold = cfg.fault_periods as usize + 1;
    let mut steps = 0;
    for (name, start) in starts(cfg) {
        for bits in 0..1u32 << 11 {
            for bus in [BusHealth::Ok, BusHealth::BusOff, BusHealth::Down] {
                for num in NUMERICS {
                    for req in requests {
                        for slip in [0.0, 0.3] {
                            let i = combo(bits, bus, num, req, slip);
                            let mut rig = start.clone();
                            let first = rig.step(&i);
                            for _ in 1..hold {
                                rig.step(&i);
                            }
                            steps += hold as u64;
                            // (e) explicitly: a fault from Active is safe within N ticks.
                            if start.chk.prev_state == State::Active && !healthy(&cfg, &i) {
                                assert_eq!(first.state, State::Fault, "{name}");
                                assert_eq!(rig.env.last_command(), rig.env.safe_command());
                            }
                        }
                    }
                }
            }
        }
    }
    steps
}

#[test]
fn exhaustive_default_config() {
    let steps = exhaustive(EnvelopeConfig::default());
    // 11 starts x 2048 x 3 x 9 x 4 x 2 combos x 4 ticks.
    assert_eq!(steps, 11 * 2048 * 3 * 9 * 4 * 2 * 4);
}

#[test]
fn exhaustive_hold_brake_and_long_release() {
    exhaustive(EnvelopeConfig {
        safe_brake_pct: 10.0,
        fault_periods: 5,
        brake_max_pct: 80.0,
        throttle_max_pct: 70.0,
        brake_rate_down_pct_s: 20.0,
        ..EnvelopeConfig::default()
    });
}

#[test]
fn exhaustive_instant_release() {
    exhaustive(EnvelopeConfig {
        fault_periods: 1,
        period_s: 0.02,
        ..EnvelopeConfig::default()
    });
}

#[test]
fn the_checker_catches_a_broken_command() {
    // A checker that cannot fail proves nothing: feed it doctored outputs.
    let cfg = EnvelopeConfig::default();
    let mut rig = Rig::new(cfg);
    rig.step(&OK);
    rig.step(&engage());
    let mut env = rig.env.clone();
    let good = env.step(&wanting(50.0, 0.0));
    let doctored = [
        Command {
            throttle_pct: 5.0,
            ..good.command
        }, // too fast a rise
        Command {
            brake_pct: 0.5,
            ..good.command
        }, // overlap
        Command {
            throttle_pct: f64::NAN,
            ..good.command
        }, // NaN
        Command {
            active: false,
            ..good.command
        }, // flag mismatch
    ];
    for bad in doctored {
        let out = Output {
            command: bad,
            applied: Request {
                throttle_pct: bad.throttle_pct,
                brake_pct: bad.brake_pct,
            },
            ..good
        };
        let mut chk = rig.chk.clone();
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            chk.check(&wanting(50.0, 0.0), &out)
        }));
        assert!(caught.is_err(), "checker missed {bad:?}");
    }
    // A release that misses its deadline.
    let mut rig = Rig::new(cfg);
    rig.step(&OK);
    rig.step(&engage());
    rig.run(wanting(0.0, 30.0), 100);
    let cancel = Inputs {
        cancel_request: true,
        ..OK
    };
    rig.step(&cancel);
    rig.step(&cancel);
    let mut env = rig.env.clone();
    let good = env.step(&cancel);
    let late = Output {
        command: Command {
            brake_pct: 1.0,
            ..good.command
        },
        applied: Request {
            throttle_pct: 0.0,
            brake_pct: 1.0,
        },
        ..good
    };
    let mut chk = rig.chk.clone();
    let caught =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| chk.check(&cancel, &late)));
    assert!(caught.is_err(), "checker missed a late release");
}

/// True if the checker, in the state `rig` left it in, rejects `out` as the answer to `i`.
fn rejects(rig: &Rig, i: &Inputs, out: &Output) -> bool {
    let mut chk = rig.chk.clone();
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| chk.check(i, out))).is_err()
}

#[test]
fn the_checker_catches_wrong_bits_set_speeds_causes_and_shaping() {
    // Each doctored output differs from the envelope's real one in one documented respect;
    // the real one must pass and every doctored one must be rejected.
    let cfg = EnvelopeConfig::default();
    let mut rig = Rig::new(cfg);
    rig.step(&OK);
    rig.step(&engage());
    rig.run(wanting(40.0, 0.0), 100);
    let mut cases: Vec<(&str, Inputs, Output, Output)> = Vec::new();
    let mut add = |what, i: Inputs, f: &dyn Fn(&mut Output)| {
        let good = rig.env.clone().step(&i);
        let mut bad = good;
        f(&mut bad);
        assert!(
            !rejects(&rig, &i, &good),
            "{what}: the real output is rejected"
        );
        cases.push((what, i, good, bad));
    };
    let stale = Inputs {
        validity: InputValidity {
            stale: true,
            ..InputValidity::OK
        },
        ..OK
    };
    add("a wrong fault bit", stale, &|o| {
        o.fault_bits = FaultBits::CRC
    });
    add("a wrong latched bit", stale, &|o| {
        o.latched_faults = FaultBits::STALE_INPUT | FaultBits::CRC
    });
    add("a wrong fault cause", stale, &|o| {
        o.event = o.event.map(|t| imcd::safety::Transition {
            cause: Cause::Faults(FaultBits::CRC),
            ..t
        })
    });
    add("a wrong set speed", wanting(40.0, 0.0), &|o| {
        o.set_speed_mps = Some(21.0)
    });
    add(
        "a set speed not taken from an accepted request",
        Inputs {
            engage_request: Some(30.0),
            ..wanting(40.0, 0.0)
        },
        &|o| o.set_speed_mps = Some(20.0),
    );
    add(
        "a wrong refusal cause",
        Inputs {
            engage_request: Some(30.0),
            brake_pedal: true,
            cancel_request: true,
            ..OK
        },
        &|o| o.refused = Some(Cause::Cancel),
    );
    add("a throttle that lags its ramp", wanting(60.0, 0.0), &|o| {
        o.command.throttle_pct = 40.25;
        o.applied.throttle_pct = 40.25
    });
    add(
        "a traction reduction off the law",
        Inputs {
            slip_ratio: 0.25,
            ..wanting(40.0, 0.0)
        },
        &|o| o.traction_reduction_pct = 40.0,
    );
    for (what, i, _good, bad) in &cases {
        assert!(rejects(&rig, i, bad), "checker missed {what}: {bad:?}");
    }

    // Slip above the threshold while traction control is off (gain 0) is not a cut: the
    // throttle must still fall at its down-rate. The old checker let any fall through here.
    let cfg = EnvelopeConfig {
        slip_gain: 0.0,
        ..EnvelopeConfig::default()
    };
    let mut rig = Rig::new(cfg);
    rig.step(&OK);
    rig.step(&engage());
    rig.run(wanting(40.0, 0.0), 100);
    let spin = Inputs {
        slip_ratio: 0.3,
        ..wanting(0.0, 0.0)
    };
    let good = rig.env.clone().step(&spin);
    assert_eq!(good.command.throttle_pct, 39.0);
    assert!(!rejects(&rig, &spin, &good));
    let cut = Output {
        command: Command {
            throttle_pct: 0.0,
            ..good.command
        },
        applied: Request {
            throttle_pct: 0.0,
            brake_pct: 0.0,
        },
        ..good
    };
    assert!(
        rejects(&rig, &spin, &cut),
        "checker let a non-cut drop at once"
    );
}

// ---- random sequences ----

fn config_strategy() -> impl Strategy<Value = EnvelopeConfig> {
    (
        prop_oneof![Just(0.01), Just(0.02), Just(0.005)],
        (10.0..=100.0f64, 10.0..=100.0f64),
        (
            1.0..=500.0f64,
            1.0..=500.0f64,
            1.0..=500.0f64,
            1.0..=500.0f64,
        ),
        1u32..=6,
        prop_oneof![Just(0.0), 0.0..=10.0f64],
        (0.05..=0.3f64, 0.0..=20.0f64, 5.0..=200.0f64),
    )
        .prop_map(
            |(period_s, (tmax, bmax), (tu, td, bu, bd), n, safe, (thr, gain, rec))| {
                EnvelopeConfig {
                    period_s,
                    throttle_max_pct: tmax,
                    brake_max_pct: bmax,
                    throttle_rate_up_pct_s: tu,
                    throttle_rate_down_pct_s: td,
                    brake_rate_up_pct_s: bu,
                    brake_rate_down_pct_s: bd,
                    fault_periods: n,
                    safe_brake_pct: safe,
                    slip_threshold: thr,
                    slip_gain: gain,
                    traction_recovery_pct_s: rec,
                    ..EnvelopeConfig::default()
                }
            },
        )
}

/// A number that is usually ordinary and occasionally NaN or infinite.
fn number(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        40 => lo..=hi,
        4 => Just(0.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
    ]
}

/// Mostly-healthy inputs with rare faults, so sequences spend time in every state.
fn inputs_strategy() -> impl Strategy<Value = Inputs> {
    let rare = || prop::bool::weighted(0.03);
    (
        (prop::bool::weighted(0.08), number(-5.0, 80.0)),
        (rare(), prop::bool::weighted(0.05)),
        (rare(), rare(), rare(), rare()),
        prop_oneof![30 => Just(BusHealth::Ok), 1 => Just(BusHealth::BusOff), 1 => Just(BusHealth::Down)],
        (rare(), rare(), rare(), rare()),
        prop_oneof![10 => Just(0.0), 5 => -0.5..=0.8f64, 1 => number(-1.0, 1.0)],
        prop_oneof![20 => 0.0..=60.0f64, 1 => number(-10.0, 300.0)],
        (number(-20.0, 120.0), prop_oneof![3 => Just(0.0), 1 => number(-20.0, 120.0)]),
    )
        .prop_map(
            |((eng, set), (cancel, pedal), (stale, crc, ctr, range), bus, (overrun, foreign, bad_cfg, send_fail), slip, speed, (rt, rb))| {
                Inputs {
                    engage_request: eng.then_some(set),
                    cancel_request: cancel,
                    brake_pedal: pedal,
                    validity: InputValidity {
                        stale,
                        bad_crc: crc,
                        bad_counter: ctr,
                        out_of_range: range,
                    },
                    bus,
                    loop_healthy: !overrun,
                    foreign_sender: foreign,
                    config_ok: !bad_cfg,
                    send_ok: !send_fail,
                    slip_ratio: slip,
                    measured_speed_mps: speed,
                    requested: Request {
                        throttle_pct: rt,
                        brake_pct: rb,
                    },
                }
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn random_sequences_hold_every_invariant(
        cfg in config_strategy(),
        seq in prop::collection::vec(inputs_strategy(), 200),
    ) {
        let mut rig = Rig::new(cfg);
        for i in &seq {
            rig.step(i);
        }
    }

    /// Traction control only ever lowers throttle and never changes the brake: the same
    /// sequence with and without wheelspin (finite slip, no brake requests).
    #[test]
    fn traction_only_lowers_throttle(
        cfg in config_strategy(),
        seq in prop::collection::vec(inputs_strategy(), 200),
        slips in prop::collection::vec(-0.5..=2.0f64, 200),
    ) {
        let mut grip = Rig::new(cfg);
        let mut spin = Rig::new(cfg);
        for (i, slip) in seq.iter().zip(&slips) {
            let base = Inputs {
                slip_ratio: 0.0,
                requested: Request { brake_pct: 0.0, ..i.requested },
                ..*i
            };
            let a = grip.step(&base);
            let b = spin.step(&Inputs { slip_ratio: *slip, ..base });
            prop_assert_eq!(a.state, b.state);
            prop_assert!(b.command.throttle_pct <= a.command.throttle_pct + EPS);
            prop_assert_eq!(a.command.brake_pct, b.command.brake_pct);
            prop_assert_eq!(a.traction_reduction_pct, 0.0);
        }
    }
}
