//! Behaviour of the whole envelope through `step`, one scenario per test. The exhaustive and
//! randomised invariant checks are in `tests/safety_invariants.rs`.

use super::*;

const OK: Inputs = Inputs::nominal();
const SET_MPS: f64 = 25.0;

fn env_with(cfg: EnvelopeConfig) -> Envelope {
    Envelope::new(cfg).expect("valid config")
}

fn env() -> Envelope {
    env_with(EnvelopeConfig::default())
}

fn engage() -> Inputs {
    Inputs {
        engage_request: Some(SET_MPS),
        ..OK
    }
}

fn wanting(throttle_pct: f64, brake_pct: f64) -> Inputs {
    Inputs {
        requested: Request {
            throttle_pct,
            brake_pct,
        },
        ..OK
    }
}

/// Steps `n` times with `inputs`, returning the last output.
fn run(e: &mut Envelope, inputs: Inputs, n: usize) -> Output {
    let mut out = e.step(&inputs);
    for _ in 1..n {
        out = e.step(&inputs);
    }
    out
}

/// An envelope Active with the given command reached (defaults: 0.5 %/tick up).
fn active_at(throttle_pct: f64, brake_pct: f64) -> Envelope {
    let mut e = env();
    e.step(&OK);
    assert!(e.step(&engage()).engaged_now);
    let ticks = (throttle_pct.max(brake_pct) / 0.5).ceil() as usize + 1;
    let out = run(&mut e, wanting(throttle_pct, brake_pct), ticks);
    assert_eq!(out.command.throttle_pct, throttle_pct);
    assert_eq!(out.command.brake_pct, brake_pct);
    e
}

fn stale() -> InputValidity {
    InputValidity {
        stale: true,
        ..InputValidity::OK
    }
}

#[test]
fn start_up_waits_in_off_without_latching_then_arms() {
    let mut e = env();
    let out = run(
        &mut e,
        Inputs {
            validity: stale(),
            ..OK
        },
        50,
    );
    assert_eq!(out.state, State::Off);
    assert_eq!(out.event, None);
    assert_eq!(out.fault_bits, FaultBits::STALE_INPUT);
    assert_eq!(out.latched_faults, FaultBits::EMPTY);
    assert_eq!(out.command, e.safe_command());
    let out = e.step(&OK);
    assert_eq!(
        out.event,
        Some(Transition {
            from: State::Off,
            to: State::Standby,
            cause: Cause::Armed
        })
    );
}

#[test]
fn engage_refused_in_off_while_unhealthy_says_why() {
    let mut e = env();
    let out = e.step(&Inputs {
        bus: BusHealth::Down,
        ..engage()
    });
    assert_eq!(out.state, State::Off);
    assert_eq!(out.refused, Some(Cause::Faults(FaultBits::BUS_DOWN)));
}

#[test]
fn engage_from_off_on_a_healthy_tick_goes_straight_to_active_and_holds() {
    let mut e = env();
    let out = e.step(&Inputs {
        requested: Request {
            throttle_pct: 80.0,
            brake_pct: 0.0,
        },
        ..engage()
    });
    assert_eq!(out.state, State::Active);
    assert!(out.engaged_now);
    assert_eq!(out.set_speed_mps, Some(SET_MPS));
    // The unreset controller's request is ignored on the engage tick.
    assert_eq!(
        out.command,
        Command {
            throttle_pct: 0.0,
            brake_pct: 0.0,
            active: true
        }
    );
    let out = e.step(&wanting(80.0, 0.0));
    assert!(!out.engaged_now);
    assert_eq!(out.command.throttle_pct, 0.5);
}

#[test]
fn engage_refused_with_pedal_and_the_held_request_never_engages_later() {
    let mut e = env();
    e.step(&OK);
    let out = e.step(&Inputs {
        brake_pedal: true,
        ..engage()
    });
    assert_eq!(out.state, State::Standby);
    assert_eq!(out.refused, Some(Cause::BrakePedal));
    assert!(out.fault_bits.contains(FaultBits::BRAKE_PEDAL));
    // The same request still present after the pedal is released: not fresh.
    let out = run(&mut e, engage(), 20);
    assert_eq!(out.state, State::Standby);
    assert_eq!(out.refused, None);
    // Gone for a tick, then back: a fresh edge.
    e.step(&OK);
    assert!(e.step(&engage()).engaged_now);
}

#[test]
fn engage_refused_for_cancel_and_for_set_speed() {
    let mut e = env();
    e.step(&OK);
    let out = e.step(&Inputs {
        cancel_request: true,
        ..engage()
    });
    assert_eq!(
        (out.state, out.refused),
        (State::Standby, Some(Cause::Cancel))
    );
    e.step(&OK);
    let out = e.step(&Inputs {
        engage_request: Some(70.5),
        ..OK
    });
    assert_eq!(
        (out.state, out.refused),
        (State::Standby, Some(Cause::InvalidSetSpeed))
    );
}

#[test]
fn fault_in_standby_latches_and_refuses_the_engage_of_that_tick() {
    let mut e = env();
    e.step(&OK);
    let out = e.step(&Inputs {
        validity: stale(),
        ..engage()
    });
    assert_eq!(out.state, State::Fault);
    assert_eq!(
        out.event.map(|t| t.cause),
        Some(Cause::Faults(FaultBits::STALE_INPUT))
    );
    assert_eq!(out.refused, Some(Cause::Faults(FaultBits::STALE_INPUT)));
    // Healthy again: still latched, showing why.
    let out = run(&mut e, OK, 10);
    assert_eq!(out.state, State::Fault);
    assert_eq!(out.fault_bits, FaultBits::EMPTY);
    assert_eq!(out.latched_faults, FaultBits::STALE_INPUT);
}

#[test]
fn brake_pedal_disengages_at_once_and_releases_the_brake_at_once() {
    let mut e = active_at(0.0, 30.0);
    let out = e.step(&Inputs {
        brake_pedal: true,
        ..wanting(0.0, 30.0)
    });
    assert_eq!(
        out.event,
        Some(Transition {
            from: State::Active,
            to: State::Standby,
            cause: Cause::BrakePedal
        })
    );
    assert_eq!(out.command, e.safe_command());
    assert_eq!(out.set_speed_mps, None);
}

#[test]
fn cancel_disengages_at_once_throttle_drops_and_brake_releases_within_fault_periods() {
    let mut e = active_at(20.0, 0.0);
    let out = e.step(&Inputs {
        cancel_request: true,
        ..wanting(20.0, 0.0)
    });
    assert_eq!(out.state, State::Standby);
    assert_eq!(out.event.map(|t| t.cause), Some(Cause::Cancel));
    assert_eq!(out.command, e.safe_command());

    // Braking at 30 %: 20, 10, 0 over the 3 default fault periods.
    let mut e = active_at(0.0, 30.0);
    let cancel = Inputs {
        cancel_request: true,
        ..wanting(0.0, 30.0)
    };
    let brakes: Vec<f64> = (0..4).map(|_| e.step(&cancel).command.brake_pct).collect();
    assert_eq!(brakes, [20.0, 10.0, 0.0, 0.0]);
}

#[test]
fn stale_input_from_active_reaches_safe_within_fault_periods() {
    for fault_periods in [1, 2, 3, 7] {
        let cfg = EnvelopeConfig {
            fault_periods,
            ..EnvelopeConfig::default()
        };
        let mut e = env_with(cfg);
        e.step(&OK);
        e.step(&engage());
        run(&mut e, wanting(0.0, 40.0), 100);
        let bad = Inputs {
            validity: stale(),
            ..wanting(0.0, 40.0)
        };
        let first = e.step(&bad);
        assert_eq!(first.state, State::Fault);
        assert_eq!(first.command.throttle_pct, 0.0);
        assert!(!first.command.active);
        let mut out = first;
        for _ in 1..fault_periods {
            out = e.step(&bad);
        }
        assert_eq!(out.command, e.safe_command(), "N = {fault_periods}");
    }
}

#[test]
fn fault_clears_only_with_healthy_inputs_and_a_fresh_engage() {
    let mut e = active_at(10.0, 0.0);
    e.step(&Inputs {
        bus: BusHealth::BusOff,
        ..OK
    });
    // Engage while still unhealthy: refused.
    let out = e.step(&Inputs {
        bus: BusHealth::BusOff,
        ..engage()
    });
    assert_eq!(out.state, State::Fault);
    assert_eq!(out.refused, Some(Cause::Faults(FaultBits::BUS_OFF)));
    // Healthy, but that request is no longer fresh.
    assert_eq!(e.step(&engage()).state, State::Fault);
    e.step(&OK);
    let out = e.step(&engage());
    assert_eq!(
        out.event,
        Some(Transition {
            from: State::Fault,
            to: State::Active,
            cause: Cause::Engage
        })
    );
    assert!(out.engaged_now);
    assert_eq!(out.latched_faults, FaultBits::EMPTY);
}

#[test]
fn latched_bits_accumulate_while_in_fault() {
    let mut e = active_at(10.0, 0.0);
    e.step(&Inputs {
        loop_healthy: false,
        ..OK
    });
    let out = e.step(&Inputs {
        config_ok: false,
        ..OK
    });
    assert_eq!(
        out.latched_faults,
        FaultBits::LOOP_OVERRUN | FaultBits::CONFIG
    );
    assert_eq!(out.fault_bits, FaultBits::CONFIG);
}

#[test]
fn foreign_sender_latches_even_from_off() {
    let mut e = env();
    let out = e.step(&Inputs {
        foreign_sender: true,
        validity: stale(),
        ..OK
    });
    assert_eq!(out.state, State::Fault);
    assert_eq!(run(&mut e, OK, 10).state, State::Fault);
    assert!(e.step(&engage()).engaged_now);
}

#[test]
fn an_accepted_request_while_active_changes_the_set_speed_only() {
    let mut e = active_at(10.0, 0.0);
    e.step(&wanting(10.0, 0.0));
    let out = e.step(&Inputs {
        engage_request: Some(30.0),
        ..wanting(10.0, 0.0)
    });
    assert_eq!(out.state, State::Active);
    assert_eq!(out.event, None);
    assert!(!out.engaged_now);
    assert_eq!(out.set_speed_mps, Some(30.0));
    assert_eq!(out.command.throttle_pct, 10.0);
    e.step(&wanting(10.0, 0.0));
    let out = e.step(&Inputs {
        engage_request: Some(-3.0),
        ..wanting(10.0, 0.0)
    });
    assert_eq!(out.refused, Some(Cause::InvalidSetSpeed));
    assert_eq!(out.set_speed_mps, Some(30.0));
}

#[test]
fn non_finite_request_faults_and_never_reaches_the_bus() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut e = active_at(30.0, 0.0);
        let out = e.step(&wanting(bad, 0.0));
        assert_eq!(out.state, State::Fault);
        assert!(out.fault_bits.contains(FaultBits::CONTROLLER));
        assert_eq!(out.command, e.safe_command());
        let mut e = active_at(0.0, 10.0);
        let out = e.step(&wanting(0.0, bad));
        assert_eq!(out.state, State::Fault);
        assert!(out.command.brake_pct.is_finite() && out.command.brake_pct < 10.0);
    }
}

#[test]
fn traction_cuts_throttle_at_once_and_recovers_at_the_configured_rate() {
    let mut e = active_at(40.0, 0.0);
    // Slip 0.25: factor 1 - 5 (0.25 - 0.15) = 0.5, throttle 40 -> 20 at once, no brake.
    let spin = Inputs {
        slip_ratio: 0.25,
        ..wanting(40.0, 0.0)
    };
    let out = e.step(&spin);
    assert_eq!(out.command.throttle_pct, 20.0);
    assert_eq!(out.command.brake_pct, 0.0);
    assert!((out.traction_reduction_pct - 50.0).abs() < 1e-9);
    assert_eq!(out.state, State::Active);
    // Grip again: factor +0.005/tick (50 %/s), so throttle = 40 f rises 0.2 %/tick (under
    // the 0.5 %/tick up-rate) and is back at 40 after 100 ticks = 1 s.
    for tick in 1..=100 {
        let out = e.step(&wanting(40.0, 0.0));
        let f = (0.5 + 0.005 * f64::from(tick)).min(1.0);
        assert!(
            (out.command.throttle_pct - 40.0 * f).abs() < 1e-9,
            "tick {tick}"
        );
        assert!((out.traction_reduction_pct - 100.0 * (1.0 - f)).abs() < 1e-9);
        assert_eq!(out.command.brake_pct, 0.0);
    }
    assert_eq!(e.step(&wanting(40.0, 0.0)).command.throttle_pct, 40.0);
}

#[test]
fn traction_never_touches_the_brake() {
    let mut e = active_at(0.0, 20.0);
    let out = run(
        &mut e,
        Inputs {
            slip_ratio: 0.9,
            ..wanting(0.0, 20.0)
        },
        10,
    );
    assert_eq!(out.command.brake_pct, 20.0);
    assert_eq!(out.traction_reduction_pct, 100.0);
}

#[test]
fn hold_brake_is_the_safe_command_and_releases_smoothly_on_engage() {
    let cfg = EnvelopeConfig {
        safe_brake_pct: 10.0,
        ..EnvelopeConfig::default()
    };
    let mut e = env_with(cfg);
    let out = e.step(&OK);
    assert_eq!(
        out.command,
        Command {
            throttle_pct: 0.0,
            brake_pct: 10.0,
            active: false
        }
    );
    let out = e.step(&engage());
    assert_eq!(out.command.brake_pct, 10.0);
    assert!(out.command.active);
    // Asked for throttle: the brake ramps off at -1 %/tick first, then throttle rises.
    let out = run(&mut e, wanting(30.0, 0.0), 10);
    assert_eq!(
        (out.command.throttle_pct, out.command.brake_pct),
        (0.0, 0.0)
    );
    let out = e.step(&wanting(30.0, 0.0));
    assert_eq!(
        (out.command.throttle_pct, out.command.brake_pct),
        (0.5, 0.0)
    );
    // Cancel from throttle: the hold brake is back within 3 ticks.
    let c = Inputs {
        cancel_request: true,
        ..OK
    };
    let brakes: Vec<f64> = (0..3).map(|_| e.step(&c).command.brake_pct).collect();
    assert!((brakes[0] - 10.0 / 3.0).abs() < 1e-9);
    assert_eq!(brakes[2], 10.0);
}

#[test]
fn engaged_now_is_true_exactly_on_entering_active() {
    let mut e = env();
    let script = [OK, engage(), OK, OK, engage(), OK];
    let flags: Vec<bool> = script.iter().map(|i| e.step(i).engaged_now).collect();
    assert_eq!(flags, [false, true, false, false, false, false]);
}

#[test]
fn new_rejects_an_invalid_config() {
    let cfg = EnvelopeConfig {
        period_s: -1.0,
        ..EnvelopeConfig::default()
    };
    assert!(matches!(
        Envelope::new(cfg),
        Err(SafetyConfigError::OutOfRange {
            field: "period_s",
            ..
        })
    ));
}

#[test]
fn send_failure_from_active_faults_latches_and_needs_a_fresh_engage() {
    let mut e = active_at(0.0, 30.0);
    let lost = Inputs {
        send_ok: false,
        ..wanting(0.0, 30.0)
    };
    let first = e.step(&lost);
    assert_eq!(first.state, State::Fault);
    assert_eq!(
        first.event.map(|t| t.cause),
        Some(Cause::Faults(FaultBits::SEND_FAILED))
    );
    assert!(first.fault_bits.contains(FaultBits::SEND_FAILED));
    assert_eq!(first.command.throttle_pct, 0.0);
    assert!(!first.command.active);
    // The brake is released along the ramp, as for any fault.
    assert!(first.command.brake_pct > 0.0 && first.command.brake_pct < 30.0);
    let mut out = first;
    for _ in 1..EnvelopeConfig::default().fault_periods {
        out = e.step(&lost);
    }
    assert_eq!(out.command, e.safe_command());
    // Sending works again: still latched, and an engage while it failed is refused.
    let refused = e.step(&Inputs {
        send_ok: false,
        ..engage()
    });
    assert_eq!(refused.refused, Some(Cause::Faults(FaultBits::SEND_FAILED)));
    let out = e.step(&OK);
    assert_eq!(out.state, State::Fault);
    assert!(out.latched_faults.contains(FaultBits::SEND_FAILED));
    assert!(e.step(&engage()).engaged_now);
}

#[test]
fn net_pct_is_throttle_minus_brake() {
    let c = |throttle_pct, brake_pct| Command {
        throttle_pct,
        brake_pct,
        active: true,
    };
    assert_eq!(c(30.0, 0.0).net_pct(), 30.0);
    assert_eq!(c(0.0, 20.0).net_pct(), -20.0);
    assert_eq!(c(0.0, 0.0).net_pct(), 0.0);
}

#[test]
fn fault_bits_intersect_with_and() {
    let a = FaultBits::STALE_INPUT | FaultBits::CRC;
    let b = FaultBits::CRC | FaultBits::BUS_OFF;
    assert_eq!(a & b, FaultBits::CRC);
    assert_eq!(a & FaultBits::BUS_DOWN, FaultBits::EMPTY);
    assert_eq!((a | FaultBits::BRAKE_PEDAL) & FaultBits::FAULTS, a);
}

#[test]
fn every_cause_has_its_log_text() {
    let texts: Vec<String> = [
        Cause::Armed,
        Cause::Engage,
        Cause::Cancel,
        Cause::BrakePedal,
        Cause::Faults(FaultBits::STALE_INPUT),
        Cause::InvalidSetSpeed,
    ]
    .iter()
    .map(ToString::to_string)
    .collect();
    assert_eq!(
        texts,
        [
            "armed",
            "engage request",
            "cancel request",
            "brake pedal",
            "faults STALE_INPUT",
            "set speed out of range"
        ]
    );
    let states: Vec<String> = [State::Off, State::Standby, State::Active, State::Fault]
        .iter()
        .map(ToString::to_string)
        .collect();
    assert_eq!(states, ["off", "standby", "active", "fault"]);
}

#[test]
fn config_returns_the_validated_config() {
    let cfg = EnvelopeConfig {
        safe_brake_pct: 5.0,
        fault_periods: 7,
        ..EnvelopeConfig::default()
    };
    assert_eq!(env_with(cfg).config(), &cfg);
}

#[test]
fn slip_exactly_at_the_threshold_is_grip() {
    // traction.rs: s <= s0 grips, so drive recovers on that tick and nothing is cut.
    let mut e = active_at(40.0, 0.0);
    let out = e.step(&Inputs {
        slip_ratio: 0.25,
        ..wanting(40.0, 0.0)
    });
    assert!((out.traction_reduction_pct - 50.0).abs() < 1e-9);
    let at = e.step(&Inputs {
        slip_ratio: EnvelopeConfig::default().slip_threshold,
        ..wanting(10.0, 0.0)
    });
    // Recovered by 0.005 of full drive; the throttle (20 %) falls toward 10 x 0.505 at the
    // 1 %/tick down-rate, not at once.
    assert!((at.traction_reduction_pct - 49.5).abs() < 1e-9);
    assert!((at.command.throttle_pct - 19.0).abs() < 1e-9);
}
