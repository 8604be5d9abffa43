//! imcd's control loop over the in-memory CAN bus against a scripted plant (eq 4.9, ZOH at
//! the loop period, around 20 m/s): engage, tracking, cancel, brake pedal, stale input, CRC
//! and counter faults, a foreign sender, the status frame, bumpless engagement, and a property
//! test of the command limits over random scripts. The commands and the status are checked as
//! frames decoded from the bus (the rig in `daemon_loop/harness.rs` does the decoding); the
//! loop's own `TickOutput` is checked alongside them (its state, the inputs it saw) and is what
//! the status frame must agree with.
//!
//! Configs: `systemd/imcd.toml` (the shipped defaults) for the safety checks,
//! `tests/fixtures/daemon/tracking.toml` (limits wide open) for comparing with the simulation,
//! `tests/fixtures/daemon/rig.toml` (a hold brake outside Active, slower fault handling).

#[path = "daemon_loop/harness.rs"]
mod harness;

use std::sync::OnceLock;

use harness::{Actuator, Built, Rig, Tick, RIG, SHIPPED, TRACKING, V0_MPS};
use imcd::can::RxConfig;
use imcd::imc::simulate::{simulate, DisturbanceKind, Scenario};
use imcd::safety::{BusHealth, FaultBits, State};
use proptest::prelude::*;

/// One quantum of THROTTLE_PCT / BRAKE_PCT on the bus (factor 0.01 in the DBC), plus rounding.
const PCT_QUANTUM: f64 = 0.01 + 1e-9;

fn built(which: &str) -> &'static Built {
    static SHIPPED_B: OnceLock<Built> = OnceLock::new();
    static TRACKING_B: OnceLock<Built> = OnceLock::new();
    static RIG_B: OnceLock<Built> = OnceLock::new();
    let cell = match which {
        SHIPPED => &SHIPPED_B,
        TRACKING => &TRACKING_B,
        RIG => &RIG_B,
        other => panic!("unknown config {other}"),
    };
    cell.get_or_init(|| Built::load(which))
}

/// The safe command as it must appear on the bus.
fn safe(b: &Built) -> Actuator {
    Actuator {
        throttle_pct: 0.0,
        brake_pct: b.cfg.safety.safe_brake_pct,
        active: false,
    }
}

fn effort_of(b: &Built, pct_brake: f64) -> f64 {
    -pct_brake / b.cfg.actuator.brake_pct_per_unit
}

/// A rig whose plant is at the steady state of the safe command (so Standby is a steady
/// state), run until armed.
fn armed(b: &Built) -> Rig {
    let mut rig = Rig::new(b);
    rig.settle_plant_at(effort_of(b, b.cfg.safety.safe_brake_pct));
    let ticks = rig.run(20);
    let last = ticks.last().unwrap();
    assert_eq!(
        last.out.safety.state,
        State::Standby,
        "armed after 20 periods"
    );
    assert_eq!(last.cmd, safe(b), "the safe command while Standby");
    rig
}

/// Armed, then engaged at `set_speed_mps` and run for `settle_s`.
fn engaged(b: &Built, set_speed_mps: f64, settle_s: f64) -> Rig {
    let mut rig = armed(b);
    let t = rig.press_engage(set_speed_mps);
    assert_eq!(t.last().unwrap().out.safety.state, State::Active);
    let n = (settle_s * b.cfg.run_loop.rate_hz) as usize;
    let ticks = rig.run(n);
    assert!(ticks.iter().all(|t| t.cmd.active), "stays Active");
    rig
}

fn status_after(ticks: &[Tick], k: u64) -> harness::Status {
    ticks
        .iter()
        .filter(|t| t.k >= k)
        .find_map(|t| t.status)
        .expect("a status frame follows")
}

// ---------------------------------------------------------------------------------------
// Engage and tracking
// ---------------------------------------------------------------------------------------

/// Engages on the edge and tracks v0 + 1 m/s; the loop's response agrees with the closed-loop
/// simulation of the same design to `tol_mps`.
fn engage_and_track(which: &str, tol_mps: f64) {
    let b = built(which);
    let mut rig = armed(b);
    // REQUEST = 0 with a different set speed is no engage.
    rig.driver.set_speed_mps = V0_MPS + 1.0;
    let quiet = rig.run(30);
    assert!(quiet
        .iter()
        .all(|t| t.out.safety.state == State::Standby && t.cmd == safe(b)));

    rig.driver.request = 1.0;
    let e = rig.step();
    assert_eq!(
        e.out.safety.state,
        State::Active,
        "Active on the edge's tick"
    );
    assert!(e.cmd.active, "ACTIVE = 1 in that tick's ACTUATOR_CMD");
    assert_eq!(
        e.cmd.throttle_pct, 0.0,
        "the engage tick holds the previous command"
    );

    let duration_s = 90.0;
    let n = (duration_s * b.cfg.run_loop.rate_hz) as usize;
    let ticks = rig.run(n);
    assert!(ticks.iter().all(|t| t.cmd.active));
    assert_eq!(status_after(&ticks, e.k).state, State::Active.code());
    let set = V0_MPS + 1.0;

    // Steady state, judged over the last 10 s of a 90 s window (the closed loop settles in
    // about 9 s; eq 4.9's lightly damped pair at -0.0037 +- 0.247j rings on for minutes at a
    // few cm/s once excited by a rate-limited command, so this is a band, not a settling time).
    let tail = &ticks[ticks.len() - (10.0 * b.cfg.run_loop.rate_hz) as usize..];
    let worst = tail
        .iter()
        .map(|t| (t.speed_mps - set).abs())
        .fold(0.0, f64::max);
    assert!(
        worst <= 0.02 * set,
        "{which}: within 2 % of the set point ({worst} m/s off)"
    );
    // Much tighter than that in fact: within 5 % of the 1 m/s step (integral action; the
    // residue is the 0.01 m/s speed quantum and the ring above).
    assert!(
        worst <= 0.05,
        "{which}: within 0.05 m/s of the set point ({worst})"
    );

    // The simulation of the same design (no quantisation, no limits, same controller): the
    // controller first computes on the tick after the engage tick, so loop tick e.k + 1 + j is
    // simulation sample j.
    let (sim, figs) = simulate(
        b.prepared.design(),
        &Scenario {
            duration_s,
            setpoint: 1.0,
            disturbance: DisturbanceKind::None,
            // The loop's reference is shaped as configured; the simulation shapes it alike.
            setpoint_shaping: (b.cfg.setpoint.profile == imcd::imc::setpoint::Profile::Shaped)
                .then_some(b.cfg.setpoint),
            ..Scenario::default()
        },
    )
    .unwrap();
    assert!(figs.diverged_at_s.is_none());
    let mut dev = 0.0_f64;
    for t in &ticks {
        let j = (t.k - e.k - 1) as usize;
        if j < sim.y.len() {
            dev = dev.max((t.speed_mps - V0_MPS - sim.y[j]).abs());
        }
    }
    assert!(
        dev <= tol_mps,
        "{which}: the loop departs from the simulation by {dev} m/s (tolerance {tol_mps})"
    );
}

#[test]
fn engage_and_tracking_with_open_limits_agree_with_the_simulation() {
    // Limits wide open: the loop differs from the simulation only by the bus quantisation
    // (speed 0.01 m/s, throttle 0.01 %), so the two agree to one speed quantum (measured
    // 0.003 m/s).
    engage_and_track(TRACKING, 0.01);
}

#[test]
fn engage_and_tracking_with_the_shipped_limits() {
    // The shipped throttle up-rate (50 %/s = 0.5 %/tick) delays the simulation's initial 6.9 %
    // by 13 ticks; the model is told the applied command, so the controller never sees that
    // shortfall and its effect rings at the plant's slow mode (measured 0.027 m/s at worst).
    // 5 % of the step allows for that and still catches a wrong gain or set point.
    engage_and_track(SHIPPED, 0.05);
}

#[test]
fn a_request_held_when_imcd_starts_does_not_engage() {
    // The driver interface already says REQUEST = 1 (e.g. imcd restarted while cruising):
    // there is no press, so no engage until a fresh one.
    let b = built(SHIPPED);
    let mut rig = Rig::new(b);
    rig.driver.request = 1.0;
    rig.driver.set_speed_mps = V0_MPS + 1.0;
    let ticks = rig.run(100);
    assert!(
        ticks.iter().all(|t| !t.cmd.active),
        "engaged on a held request at start: {:?}",
        ticks.iter().find(|t| t.cmd.active).map(|t| t.k)
    );
    assert_eq!(ticks.last().unwrap().out.safety.state, State::Standby);
    let e = rig.press_engage(V0_MPS + 1.0);
    assert!(e.last().unwrap().cmd.active, "a fresh press engages");
}

#[test]
fn a_refused_set_speed_is_not_controlled_to() {
    // While Active at 21 m/s the driver asks for a set speed above speed_max_mps (refused by
    // the envelope), then shows a new SET_SPEED with REQUEST = 0 (no request at all): the loop
    // must keep controlling to the accepted 21 m/s.
    let b = built(SHIPPED);
    let set = V0_MPS + 1.0;
    let mut rig = engaged(b, set, 30.0);
    rig.driver.set_speed_mps = b.cfg.safety.speed_max_mps + 5.0;
    let mut ticks = rig.run(1500);
    rig.driver.request = 0.0;
    rig.driver.set_speed_mps = 30.0;
    ticks.extend(rig.run(1500));
    assert!(ticks.iter().all(|t| t.cmd.active), "stays Active");
    let worst = ticks
        .iter()
        .map(|t| (t.speed_mps - set).abs())
        .fold(0.0, f64::max);
    assert!(
        worst <= 0.05,
        "speed left the accepted set point by {worst} m/s"
    );
    // The status frame's SPEED_ERROR is against the accepted set speed too.
    let s = status_after(&ticks, ticks.last().unwrap().k - 20);
    assert!(s.speed_error_mps.abs() <= 0.06, "{s:?}");

    // An accepted change (a press at 22 m/s) is controlled to.
    let e = rig.press_engage(set + 1.0);
    assert!(e.iter().all(|t| t.cmd.active));
    let ticks = rig.run(6000);
    let tail = &ticks[ticks.len() - 1000..];
    let worst = tail
        .iter()
        .map(|t| (t.speed_mps - (set + 1.0)).abs())
        .fold(0.0, f64::max);
    assert!(
        worst <= 0.05,
        "the new set speed was not reached: {worst} m/s off"
    );
}

// ---------------------------------------------------------------------------------------
// Cancel and brake pedal
// ---------------------------------------------------------------------------------------

#[test]
fn cancel_disengages_on_the_tick_it_is_seen_and_re_engage_needs_a_fresh_press() {
    let b = built(SHIPPED);
    let mut rig = engaged(b, V0_MPS + 1.0, 20.0);
    let before = rig.step();
    assert!(
        before.cmd.throttle_pct > 0.0,
        "holding 21 m/s takes throttle"
    );

    rig.driver.request = 2.0;
    let c = rig.step();
    assert!(c.out.inputs.cancel_request, "the cancel arrived this tick");
    assert!(!c.cmd.active, "ACTIVE = 0 on the cancel's tick");
    assert_eq!(c.cmd.throttle_pct, 0.0, "throttle 0 on the cancel's tick");
    assert_eq!(c.out.safety.state, State::Standby);
    let after = rig.run(100);
    assert!(after.iter().all(|t| t.cmd == safe(b)));
    assert_eq!(status_after(&after, c.k).state, State::Standby.code());

    // Back to REQUEST = 0: nothing happens.
    rig.driver.request = 0.0;
    let idle = rig.run(100);
    assert!(idle.iter().all(|t| t.cmd == safe(b)));
    // A press engages.
    rig.driver.request = 1.0;
    let e = rig.step();
    assert!(e.cmd.active);
    assert_eq!(e.out.safety.state, State::Active);
}

fn brake_pedal(which: &str) {
    let b = built(which);
    let mut rig = engaged(b, V0_MPS - 2.0, 20.0);
    let before = rig.step();
    assert!(before.cmd.brake_pct > 0.0, "slowing down takes brake");

    rig.sensors.brake_pressed = true;
    let p = rig.step();
    assert!(p.out.inputs.brake_pedal);
    assert!(!p.cmd.active, "ACTIVE = 0 on the pedal's tick");
    assert_eq!(p.cmd.throttle_pct, 0.0);
    assert_eq!(
        p.cmd.brake_pct, b.cfg.safety.safe_brake_pct,
        "the driver brakes: straight to the safe brake"
    );
    assert_eq!(p.out.safety.state, State::Standby);
    let held = rig.run(50);
    let s = status_after(&held, p.k);
    assert_eq!(s.state, State::Standby.code());
    assert!(FaultBits::from_bits_truncate(s.fault_bits).contains(FaultBits::BRAKE_PEDAL));

    // Pedal released, REQUEST still held at 1: no re-engage.
    rig.sensors.brake_pressed = false;
    let released = rig.run(300);
    assert!(
        released.iter().all(|t| t.cmd == safe(b)),
        "a held REQUEST = 1 re-engaged"
    );
    let e = rig.press_engage(V0_MPS - 2.0);
    assert!(e.last().unwrap().cmd.active, "a fresh press engages");
}

#[test]
fn brake_pedal_disengages_on_its_tick_and_a_held_request_does_not_re_engage() {
    brake_pedal(SHIPPED);
    brake_pedal(RIG);
}

// ---------------------------------------------------------------------------------------
// Stale input
// ---------------------------------------------------------------------------------------

/// Stops the sensor frames (`all`: both sensor messages, else VEHICLE_DYNAMICS only) while
/// Active at `set`; checks the exact detection tick, the safe command's deadline, the status
/// bit and that recovery needs the frames back and a fresh press.
fn stale(which: &str, set: f64, all: bool) {
    let b = built(which);
    let p = u64::from(b.cfg.bus.stale_periods);
    let n = u64::from(b.cfg.safety.fault_periods);
    let mut rig = engaged(b, set, 20.0);
    let last_good = rig.step();
    assert!(last_good.cmd.active);
    let moving = last_good.cmd.throttle_pct + last_good.cmd.brake_pct;
    assert!(moving > 0.0, "the command is not already the safe one");

    rig.sensors.send_dynamics = false;
    rig.sensors.send_wheels = !all;
    let ticks = rig.run((p + n + 60) as usize);
    let l = last_good.k;
    // "Older than stale_periods periods": at l + p the newest frame is exactly p periods old,
    // at l + p + 1 older.
    let fault = ticks
        .iter()
        .find(|t| !t.cmd.active)
        .expect("the loop left Active");
    assert_eq!(
        fault.k,
        l + p + 1,
        "{which}: the fault is seen when the last frame is older than stale_periods"
    );
    assert_eq!(fault.out.safety.state, State::Fault);
    assert_eq!(
        fault.cmd.throttle_pct, 0.0,
        "throttle 0 on the fault's tick"
    );
    // The safe command in full within stale_periods + fault_periods ticks of the last good
    // frame, and from then on.
    for t in ticks.iter().filter(|t| t.k >= l + p + n) {
        assert_eq!(t.cmd, safe(b), "{which}: tick {} after {l}", t.k);
    }
    // The brake release in between moves only toward the safe brake.
    let mut prev = last_good.cmd.brake_pct;
    let target = b.cfg.safety.safe_brake_pct;
    for t in ticks.iter().filter(|t| t.k >= fault.k) {
        assert!((t.cmd.brake_pct - target).abs() <= (prev - target).abs() + PCT_QUANTUM);
        prev = t.cmd.brake_pct;
    }
    let s = status_after(&ticks, fault.k);
    assert_eq!(s.state, State::Fault.code());
    assert!(FaultBits::from_bits_truncate(s.fault_bits).contains(FaultBits::STALE_INPUT));

    // Frames back, REQUEST still 1: stays in Fault with the safe command.
    rig.sensors = harness::Sensors::default();
    let back = rig.run(300);
    assert!(back.iter().all(|t| t.cmd == safe(b)));
    assert_eq!(back.last().unwrap().out.safety.state, State::Fault);
    let s = status_after(&back, back.last().unwrap().k - 10);
    assert_eq!(s.state, State::Fault.code());
    assert_eq!(s.fault_bits, 0, "no fault present any more, still latched");

    // A press while the stream is still proving itself is refused ...
    rig.sensors.send_dynamics = false;
    rig.sensors.send_wheels = !all;
    rig.run((p + 2) as usize);
    rig.sensors = harness::Sensors::default();
    rig.run(2);
    let early = rig.press_engage(set);
    assert!(
        early.iter().all(|t| !t.cmd.active),
        "engaged before the input was valid again"
    );
    // ... and one after it has recovered engages.
    rig.run(100);
    let e = rig.press_engage(set);
    assert!(e.last().unwrap().cmd.active);
    assert_eq!(e.last().unwrap().out.safety.state, State::Active);
}

#[test]
fn stale_vehicle_dynamics_gives_the_safe_command_within_budget() {
    stale(SHIPPED, V0_MPS + 1.0, false);
}

#[test]
fn stale_sensors_while_braking_release_the_brake_to_the_hold_brake_within_budget() {
    // The rig holds 5 % brake outside Active; braking at ~20 % it must ramp there.
    stale(RIG, V0_MPS - 3.0, true);
}

#[test]
fn a_silent_driver_interface_is_stale_input_too() {
    // CRUISE_CMD is 10 Hz; with the shipped cruise_stale_periods = 30 (300 ms, three cycles
    // exactly) the loop faults on the first tick at which the last frame is older than that.
    let b = built(SHIPPED);
    let p = u64::from(b.cfg.bus.cruise_stale_periods);
    assert_eq!(
        p * rig_period_ms(b) % 100,
        0,
        "a whole number of cruise cycles"
    );
    let mut rig = engaged(b, V0_MPS + 1.0, 5.0);
    rig.sensors.send_cruise = false;
    let last = rig.last_cruise_k.expect("the driver node has sent");
    let ticks = rig.run(p as usize + 20);
    let fault = ticks.iter().find(|t| !t.cmd.active).expect("faults");
    assert_eq!(fault.k, last + p + 1);
    assert_eq!(fault.out.safety.state, State::Fault);
    assert_eq!(fault.cmd.throttle_pct, 0.0);
    let s = status_after(&ticks, fault.k);
    assert!(FaultBits::from_bits_truncate(s.fault_bits).contains(FaultBits::STALE_INPUT));
}

fn rig_period_ms(b: &Built) -> u64 {
    b.cfg.run_loop.period_ns() / 1_000_000
}

// ---------------------------------------------------------------------------------------
// CRC, counter, foreign sender
// ---------------------------------------------------------------------------------------

/// Frames it takes to trip a monitor whose bucket is empty: the smallest n with
/// n * error_cost > trip_level (src/can/validity.rs).
fn frames_to_trip() -> u64 {
    let d = RxConfig::new(10_000_000, 16);
    assert_eq!(
        (d.error_cost, d.trip_level),
        (5, 10),
        "the documented defaults"
    );
    u64::from(d.trip_level / d.error_cost + 1)
}

#[test]
fn crc_errors_fault_within_the_bucket_bound_and_bad_values_are_never_used() {
    let b = built(SHIPPED);
    let mut rig = engaged(b, V0_MPS + 1.0, 20.0);
    // One corrupted frame is tolerated (bucket 5 <= 10).
    rig.sensors.corrupt_dynamics = true;
    let one = rig.step();
    rig.sensors.corrupt_dynamics = false;
    let after = rig.run(30);
    assert!(one.cmd.active && after.iter().all(|t| t.cmd.active));

    let first = rig.k;
    rig.sensors.corrupt_dynamics = true;
    let ticks = rig.run(20);
    let bound = frames_to_trip();
    let fault = ticks.iter().find(|t| !t.cmd.active).expect("faults");
    assert!(
        fault.k < first + bound,
        "fault at the {}th bad frame, bound {bound}",
        fault.k - first + 1
    );
    assert_eq!(fault.out.safety.state, State::Fault);
    assert_eq!(fault.cmd.throttle_pct, 0.0);
    let s = status_after(&ticks, fault.k);
    assert!(FaultBits::from_bits_truncate(s.fault_bits).contains(FaultBits::CRC));
    // The corrupted speed (2.56 m/s off) never reached the loop.
    for t in &ticks {
        assert!((t.out.inputs.speed_mps - t.speed_mps).abs() < 0.1);
    }
}

#[test]
fn a_frozen_counter_faults_within_the_bucket_bound() {
    let b = built(SHIPPED);
    let mut rig = engaged(b, V0_MPS + 1.0, 20.0);
    let first = rig.k;
    rig.sensors.freeze_dynamics_counter = true;
    let ticks = rig.run(20);
    // The first frozen frame repeats the last good counter, so every one is a repeat.
    let bound = frames_to_trip();
    let fault = ticks.iter().find(|t| !t.cmd.active).expect("faults");
    assert!(fault.k < first + bound, "fault at {}", fault.k - first + 1);
    assert_eq!(fault.out.safety.state, State::Fault);
    let s = status_after(&ticks, fault.k);
    assert!(FaultBits::from_bits_truncate(s.fault_bits).contains(FaultBits::COUNTER));
    assert!(!FaultBits::from_bits_truncate(s.fault_bits).contains(FaultBits::CRC));
}

#[test]
fn a_foreign_actuator_frame_faults_on_the_tick_it_arrives() {
    let b = built(SHIPPED);
    let mut rig = engaged(b, V0_MPS + 1.0, 10.0);
    rig.send_foreign_actuator_frame();
    let f = rig.step();
    assert!(f.out.inputs.foreign_sender);
    assert!(!f.cmd.active);
    assert_eq!(f.cmd.throttle_pct, 0.0);
    assert_eq!(f.out.safety.state, State::Fault);
    // The intrusion lasts one tick, and not a status tick: the next status frame must still
    // say why the loop faulted.
    assert!(f.status.is_none(), "pick a tick without a status frame");
    let ticks = rig.run(20);
    let s = status_after(&ticks, f.k);
    assert_eq!(s.state, State::Fault.code());
    assert!(
        FaultBits::from_bits_truncate(s.fault_bits).contains(FaultBits::FOREIGN_SENDER),
        "{s:?}"
    );
}

#[test]
fn a_foreign_sender_before_arming_latches_fault() {
    let b = built(SHIPPED);
    let mut rig = Rig::new(b);
    rig.sensors.send_dynamics = false;
    rig.sensors.send_wheels = false;
    rig.send_foreign_actuator_frame();
    let f = rig.step();
    assert_eq!(f.out.safety.state, State::Fault);
    assert_eq!(f.status.expect("first tick has a status").state, 3);
    assert!(FaultBits::from_bits_truncate(f.status.unwrap().fault_bits)
        .contains(FaultBits::FOREIGN_SENDER));
}

// ---------------------------------------------------------------------------------------
// Bumpless engage
// ---------------------------------------------------------------------------------------

#[test]
fn engaging_at_steady_state_holds_the_pre_engage_command() {
    for which in [RIG, SHIPPED] {
        let b = built(which);
        // A first engagement leaves the controller with state that a missed reset would show.
        let mut rig = engaged(b, V0_MPS + 1.0, 20.0);
        rig.driver.request = 2.0;
        rig.run(50);
        let pre_u = effort_of(b, b.cfg.safety.safe_brake_pct);
        rig.settle_plant_at(pre_u);
        let standby = rig.run(50);
        let pre = standby.last().unwrap();
        assert_eq!(pre.cmd, safe(b));
        let set = pre.out.inputs.speed_mps;
        assert!(
            (set - pre.speed_mps).abs() <= 0.005 + 1e-9,
            "the measured speed is the speed to the quantum"
        );
        let e = rig.press_engage(set);
        let mut after = vec![*e.last().unwrap()];
        after.extend(rig.run(300));
        assert!(after.iter().all(|t| t.cmd.active));
        for t in &after {
            let jump_t = (t.cmd.throttle_pct - pre.cmd.throttle_pct).abs();
            let jump_b = (t.cmd.brake_pct - pre.cmd.brake_pct).abs();
            assert!(
                jump_t <= 0.05 && jump_b <= 0.05,
                "{which}: tick {} after engaging: {:?} vs {:?} before",
                t.k - after[0].k,
                t.cmd,
                pre.cmd
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// Status frame
// ---------------------------------------------------------------------------------------

#[test]
fn status_is_sent_at_10_hz_and_carries_the_state() {
    let b = built(SHIPPED);
    let mut rig = Rig::new(b);
    let mut ticks = rig.run(200);
    ticks.extend(rig.press_engage(V0_MPS + 1.0));
    ticks.extend(rig.run(300));
    rig.driver.request = 2.0;
    ticks.extend(rig.run(200));
    rig.sensors.send_dynamics = false;
    ticks.extend(rig.run(100));
    rig.sensors.send_dynamics = true;
    ticks.extend(rig.run(203));
    // A one-tick fault between two status frames.
    rig.send_foreign_actuator_frame();
    ticks.extend(rig.run(27));
    let with: Vec<&Tick> = ticks.iter().filter(|t| t.status.is_some()).collect();
    let period = u64::from(b.cfg.telemetry.status_period_ms) * 1_000_000 / rig.period_ns();
    assert_eq!(period, 10);
    // Steps 0, 10, 20, ...
    assert_eq!(with.len() as u64, (ticks.len() as u64 - 1) / period + 1);
    let mut states = std::collections::BTreeSet::new();
    for w in with.windows(2) {
        assert_eq!(w[1].k - w[0].k, period, "status every {period} ticks");
        let (a, c) = (w[0].status.unwrap(), w[1].status.unwrap());
        assert_eq!(c.counter, (a.counter + 1) % 16, "alive counter");
    }
    // FAULT_BITS: every bit seen in the ticks since the previous status frame.
    let mut seen = 0;
    for t in &ticks {
        seen |= t.out.safety.fault_bits.bits();
        if let Some(s) = t.status {
            assert_eq!(s.state, t.out.safety.state.code());
            assert_eq!(s.fault_bits, seen, "tick {}", t.k);
            seen = 0;
            states.insert(s.state);
        }
    }
    assert_eq!(
        states.into_iter().collect::<Vec<_>>(),
        [1, 2, 3],
        "standby, active, fault all seen"
    );
}

// ---------------------------------------------------------------------------------------
// Property test: command limits over random scripts
// ---------------------------------------------------------------------------------------

/// One scripted event; disturbances last for their segment, driver and sensor values persist.
#[derive(Clone, Debug)]
enum Ev {
    Press(f64),
    SetSpeed(f64),
    Release,
    Cancel,
    Pedal(bool),
    Slip(f64),
    Offset(f64),
    Drop {
        wheels: bool,
        dynamics: bool,
        cruise: bool,
    },
    Corrupt,
    Freeze,
    Bus(BusHealth),
    LoopUnhealthy,
    Foreign,
    Quiet,
}

fn ev() -> impl Strategy<Value = Ev> {
    let speed = prop_oneof![8 => 10.0..35.0_f64, 1 => 0.0..81.0_f64];
    prop_oneof![
        6 => speed.clone().prop_map(Ev::Press),
        2 => speed.prop_map(Ev::SetSpeed),
        1 => Just(Ev::Release),
        1 => Just(Ev::Cancel),
        1 => any::<bool>().prop_map(Ev::Pedal),
        2 => prop_oneof![-0.3..0.1_f64, 0.1..0.8_f64].prop_map(Ev::Slip),
        2 => prop_oneof![4 => -2.0..2.0_f64, 1 => -30.0..50.0_f64].prop_map(Ev::Offset),
        2 => (any::<bool>(), any::<bool>(), any::<bool>())
            .prop_map(|(wheels, dynamics, cruise)| Ev::Drop { wheels, dynamics, cruise }),
        1 => Just(Ev::Corrupt),
        1 => Just(Ev::Freeze),
        1 => prop_oneof![Just(BusHealth::BusOff), Just(BusHealth::Down)].prop_map(Ev::Bus),
        1 => Just(Ev::LoopUnhealthy),
        1 => Just(Ev::Foreign),
        3 => Just(Ev::Quiet),
    ]
}

fn script() -> impl Strategy<Value = Vec<(Ev, usize)>> {
    prop::collection::vec((ev(), 1..40_usize), 8..24)
}

/// Applies one segment's event to the rig; returns the steps a button press took.
fn apply(rig: &mut Rig, e: &Ev) -> Vec<Tick> {
    rig.sensors.send_wheels = true;
    rig.sensors.send_dynamics = true;
    rig.sensors.send_cruise = true;
    rig.sensors.corrupt_dynamics = false;
    rig.sensors.freeze_dynamics_counter = false;
    rig.health = imcd::daemon::control_loop::LoopHealth::OK;
    match *e {
        Ev::Press(s) => return rig.press_engage(s),
        Ev::SetSpeed(s) => rig.driver.set_speed_mps = s,
        Ev::Release => rig.driver.request = 0.0,
        Ev::Cancel => rig.driver.request = 2.0,
        Ev::Pedal(p) => rig.sensors.brake_pressed = p,
        Ev::Slip(s) => rig.sensors.slip_ratio = s,
        Ev::Offset(o) => rig.sensors.speed_offset_mps = o,
        Ev::Drop {
            wheels,
            dynamics,
            cruise,
        } => {
            rig.sensors.send_wheels = !wheels;
            rig.sensors.send_dynamics = !dynamics;
            rig.sensors.send_cruise = !cruise;
        }
        Ev::Corrupt => rig.sensors.corrupt_dynamics = true,
        Ev::Freeze => rig.sensors.freeze_dynamics_counter = true,
        Ev::Bus(h) => rig.health.bus = h,
        Ev::LoopUnhealthy => rig.health.healthy = false,
        Ev::Foreign => rig.send_foreign_actuator_frame(),
        Ev::Quiet => {}
    }
    Vec::new()
}

/// Checks each decoded ACTUATOR_CMD against the limits recomputed from the config alone.
struct Limits {
    t_max: f64,
    b_max: f64,
    t_up: f64,
    t_down: f64,
    b_up: f64,
    b_down: f64,
    safe_brake: f64,
    fault_periods: u64,
    slip_threshold: f64,
    slip_gain: f64,
    /// Drive factor regained per tick below the threshold (fraction of full drive).
    recovery_step: f64,
    throttle_pct_per_unit: f64,
}

/// What the loop must have done so far, recomputed tick by tick from its inputs and the
/// documented rules (src/safety/mod.rs, traction.rs; the status frame in control_loop.rs).
#[derive(Debug, Default)]
struct Model {
    /// Traction drive factor in [0, 1] (the law in src/safety/traction.rs).
    drive_factor: f64,
    /// Spinning above the threshold with drive reduced: only then may throttle fall at once.
    cutting: bool,
    /// Every fault bit since entering Fault; empty outside it.
    latched: FaultBits,
    /// The set speed of the last accepted engage request while Active.
    set_speed_mps: Option<f64>,
    /// An engage request was present on the previous tick (a held one is no request).
    engage_last_tick: bool,
    /// Fault bits seen since the last status frame or state change, whichever is later.
    since_status: FaultBits,
}

impl Model {
    fn new() -> Model {
        Model {
            drive_factor: 1.0,
            ..Model::default()
        }
    }

    /// Advances the model by tick `t`, before `Limits::check` looks at it.
    fn update(&mut self, lim: &Limits, t: &Tick) {
        let s = &t.out.safety;
        let slip = t.out.inputs.slip_ratio;
        self.drive_factor = if !slip.is_finite() {
            0.0
        } else if slip > lim.slip_threshold {
            let wanted = 1.0 - lim.slip_gain * (slip - lim.slip_threshold);
            self.drive_factor.min(wanted.clamp(0.0, 1.0))
        } else {
            (self.drive_factor + lim.recovery_step).min(1.0)
        };
        self.cutting = (!slip.is_finite() || slip > lim.slip_threshold) && self.drive_factor < 1.0;
        self.latched = if s.state == State::Fault {
            self.latched | (s.fault_bits & FaultBits::FAULTS)
        } else {
            FaultBits::EMPTY
        };
        let fresh = t.out.inputs.engage_request.is_some() && !self.engage_last_tick;
        self.engage_last_tick = t.out.inputs.engage_request.is_some();
        let accepted = fresh && s.refused.is_none();
        self.set_speed_mps = match (s.state == State::Active, accepted) {
            (true, true) => t.out.inputs.engage_request,
            (true, false) => self.set_speed_mps,
            (false, _) => None,
        };
        if s.event.is_some() {
            self.since_status = FaultBits::EMPTY;
        }
        self.since_status |= s.fault_bits;
    }

    /// After a status frame went out: it carried `since_status`, which starts again.
    fn status_sent(&mut self) {
        self.since_status = FaultBits::EMPTY;
    }
}

impl Limits {
    fn of(b: &Built) -> Limits {
        let s = &b.cfg.safety;
        let t = b.period_s();
        Limits {
            t_max: s.throttle_max_pct,
            b_max: s.brake_max_pct,
            t_up: s.throttle_rate_up_pct_s * t,
            t_down: s.throttle_rate_down_pct_s * t,
            b_up: s.brake_rate_up_pct_s * t,
            b_down: s.brake_rate_down_pct_s * t,
            safe_brake: s.safe_brake_pct,
            fault_periods: u64::from(s.fault_periods),
            slip_threshold: s.slip_threshold,
            slip_gain: s.slip_gain,
            recovery_step: s.traction_recovery_pct_s / 100.0 * t,
            throttle_pct_per_unit: b.cfg.actuator.throttle_pct_per_unit,
        }
    }

    /// `left`: the tick Active was last left, if the loop is not Active now.
    fn check(
        &self,
        prev: Option<&Tick>,
        t: &Tick,
        left: Option<u64>,
        m: &Model,
    ) -> Result<(), String> {
        let c = t.cmd;
        let q = PCT_QUANTUM;
        let ctx = || format!("tick {}: {:?} after {:?}", t.k, c, prev.map(|p| p.cmd));
        let fail = |what: &str| Err(format!("{what} at {}", ctx()));
        if !(0.0..=self.t_max).contains(&c.throttle_pct) {
            return fail("throttle outside [0, max]");
        }
        if !(0.0..=self.b_max).contains(&c.brake_pct) {
            return fail("brake outside [0, max]");
        }
        if c.throttle_pct > 0.0 && c.brake_pct > 0.0 {
            return fail("throttle and brake both non-zero");
        }
        if !c.active && c.throttle_pct != 0.0 {
            return fail("throttle while ACTIVE = 0");
        }
        if c.active != (t.out.safety.state == State::Active) {
            return fail("ACTIVE does not match the state");
        }
        if let Some(s) = t.status {
            if s.state != t.out.safety.state.code()
                || !FaultBits::from_bits_truncate(s.fault_bits).contains(t.out.safety.fault_bits)
            {
                return fail("status frame disagrees with the loop");
            }
            if s.fault_bits != m.since_status.bits() {
                return fail(&format!(
                    "FAULT_BITS {:#x}, not the bits since the last status or state change {}",
                    s.fault_bits, m.since_status
                ));
            }
            // SPEED_ERROR: accepted set speed minus the measured speed, saturated (0.02 m/s
            // quantum), 0 outside Active.
            let want = m
                .set_speed_mps
                .map_or(0.0, |v| (v - t.out.inputs.speed_mps).clamp(-10.24, 10.22));
            if (s.speed_error_mps - want).abs() > 0.02 + 1e-9 {
                return fail(&format!("SPEED_ERROR {} is not {want}", s.speed_error_mps));
            }
        }
        if t.out.safety.latched_faults != m.latched {
            return fail(&format!(
                "latched {} is not every bit since entering Fault ({})",
                t.out.safety.latched_faults, m.latched
            ));
        }
        if t.out.safety.set_speed_mps != m.set_speed_mps {
            return fail(&format!(
                "set speed {:?} is not the last accepted one {:?}",
                t.out.safety.set_speed_mps, m.set_speed_mps
            ));
        }
        let reduction = 100.0 * (1.0 - m.drive_factor);
        if (t.out.safety.traction_reduction_pct - reduction).abs() > 1e-9 {
            return fail(&format!("traction reduction is not {reduction} %"));
        }
        let Some(p) = prev.map(|p| p.cmd) else {
            return Ok(());
        };
        match (p.active, c.active) {
            (true, true) => {
                let dt = c.throttle_pct - p.throttle_pct;
                let db = c.brake_pct - p.brake_pct;
                // Exception (src/safety/mod.rs): while the wheels spin above the threshold and
                // traction control reduces drive, throttle may fall at once, to the cut goal
                // (the requested throttle times the drive factor) and no lower.
                if dt > self.t_up + q || (!m.cutting && -dt > self.t_down + q) {
                    return fail("throttle rate");
                }
                if -dt > self.t_down + q {
                    let u = t.out.requested_effort;
                    let wanted = (u.max(0.0) * self.throttle_pct_per_unit).min(self.t_max);
                    let goal = wanted * m.drive_factor;
                    if (c.throttle_pct - goal).abs() > q {
                        return fail(&format!("a traction cut to {goal} went elsewhere"));
                    }
                }
                if db > self.b_up + q || -db > self.b_down + q {
                    return fail("brake rate");
                }
            }
            (false, true) => {
                // The engage tick holds: throttle 0, brake as it was.
                if c.throttle_pct != 0.0 || c.brake_pct != p.brake_pct {
                    return fail("engage tick moved the command");
                }
            }
            (_, false) => {
                // Outside Active (exceptions in src/safety/mod.rs): throttle is 0 at once; the
                // brake only moves toward the safe brake, at once with the pedal, and is there
                // by fault_periods ticks counting the tick of leaving.
                let to_safe = (c.brake_pct - self.safe_brake).abs();
                if to_safe > (p.brake_pct - self.safe_brake).abs() + q {
                    return fail("brake moved away from the safe brake");
                }
                let due = left.is_none_or(|l| t.k + 1 >= l + self.fault_periods);
                if (t.out.inputs.brake_pedal || due) && to_safe > q {
                    return fail("not the safe command when due");
                }
            }
        }
        Ok(())
    }
}

fn run_script(b: &Built, script: &[(Ev, usize)]) -> Result<(u64, u64), String> {
    check_ticks(b, &script_ticks(b, script))
}

/// The ticks of one script, at least 300 of them, from a fresh rig.
fn script_ticks(b: &Built, script: &[(Ev, usize)]) -> Vec<Tick> {
    const TICKS: usize = 300;
    let mut rig = Rig::new(b);
    rig.settle_plant_at(effort_of(b, b.cfg.safety.safe_brake_pct));
    let mut ticks: Vec<Tick> = rig.run(15);
    for (e, len) in script.iter().cycle() {
        if ticks.len() >= TICKS {
            break;
        }
        let start = rig.k;
        ticks.extend(apply(&mut rig, e));
        while rig.k < start + *len as u64 {
            ticks.push(rig.step());
        }
    }
    ticks
}

/// Checks every tick with [`Limits::check`]; returns the ticks Active and in Fault.
fn check_ticks(b: &Built, ticks: &[Tick]) -> Result<(u64, u64), String> {
    let lim = Limits::of(b);
    let (mut active, mut faults) = (0, 0);
    for w in ticks.windows(2) {
        assert_eq!(w[1].k, w[0].k + 1, "every step is checked");
    }
    let mut left = None;
    let mut model = Model::new();
    for i in 0..ticks.len() {
        let t = &ticks[i];
        let prev = i.checked_sub(1).map(|j| &ticks[j]);
        if t.cmd.active {
            left = None;
            active += 1;
        } else if prev.is_some_and(|p| p.cmd.active) {
            left = Some(t.k);
        }
        if t.out.safety.state == State::Fault {
            faults += 1;
        }
        model.update(&lim, t);
        lim.check(prev, t, left, &model)?;
        if t.status.is_some() {
            model.status_sent();
        }
    }
    Ok((active, faults))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn commands_hold_clamps_rates_and_exclusivity_for_random_scripts(
        script in script(),
        rig_config in any::<bool>(),
    ) {
        let b = built(if rig_config { RIG } else { SHIPPED });
        match run_script(b, &script) {
            Ok(_) => {}
            Err(e) => prop_assert!(false, "{e}"),
        }
    }
}

#[test]
fn the_random_scripts_reach_active_and_fault() {
    // The property test would prove little if its scripts never engaged or never faulted:
    // a fixed sample of them must do both often.
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let (mut engaged_runs, mut faulted_runs) = (0, 0);
    for _ in 0..32 {
        let s = script().new_tree(&mut runner).unwrap().current();
        let (a, f) = run_script(built(SHIPPED), &s).unwrap();
        engaged_runs += usize::from(a > 0);
        faulted_runs += usize::from(f > 0);
    }
    assert!(engaged_runs >= 16, "{engaged_runs} of 32 scripts engaged");
    assert!(faulted_runs >= 16, "{faulted_runs} of 32 scripts faulted");
}

#[test]
fn the_limits_checker_rejects_doctored_ticks() {
    // A checker that cannot fail proves nothing: one real run passes, and each copy of it with
    // one documented respect broken on one tick fails.
    let b = built(SHIPPED);
    let script = [
        (Ev::Press(V0_MPS + 1.0), 150),
        (Ev::Slip(0.25), 5),
        (Ev::Slip(0.0), 60),
        (Ev::Corrupt, 10),
        (Ev::Quiet, 60),
    ];
    // 15 + 150 + 5 + 60 + 10 + 60 = 300 ticks: script_ticks stops at 300, after the fault.
    let ticks = script_ticks(b, &script);
    check_ticks(b, &ticks).expect("the real run passes");
    let find = |what: &str, f: &dyn Fn(&Tick) -> bool| {
        ticks
            .iter()
            .position(f)
            .unwrap_or_else(|| panic!("the run has no tick with {what}"))
    };
    let active_status = find("a status while Active", &|t| {
        t.cmd.active && t.status.is_some() && t.k > 100
    });
    let fault = find("a Fault tick", &|t| t.out.safety.state == State::Fault);
    let fault_status = find("a status in Fault", &|t| {
        t.out.safety.state == State::Fault && t.status.is_some()
    });
    let steady = find("a steady Active tick with throttle", &|t| {
        t.cmd.active && t.k > 100 && t.cmd.throttle_pct > 1.0 && t.out.inputs.slip_ratio == 0.0
    });
    type Doctor = (&'static str, usize, fn(&mut Tick));
    let doctored: [Doctor; 5] = [
        ("a latched bit never seen", fault, |t| {
            t.out.safety.latched_faults |= FaultBits::CONFIG
        }),
        ("a set speed not accepted", active_status, |t| {
            t.out.safety.set_speed_mps = t.out.safety.set_speed_mps.map(|v| v + 1.0)
        }),
        ("FAULT_BITS with a bit not seen", fault_status, |t| {
            let s = t.status.as_mut().unwrap();
            s.fault_bits |= FaultBits::CONFIG.bits();
        }),
        ("SPEED_ERROR off the set speed", active_status, |t| {
            t.status.as_mut().unwrap().speed_error_mps += 0.5
        }),
        (
            "a throttle dropped at once with no traction cut",
            steady,
            |t| t.cmd.throttle_pct = 0.0,
        ),
    ];
    for (what, j, doctor) in doctored {
        let mut bad = ticks.clone();
        doctor(&mut bad[j]);
        assert!(check_ticks(b, &bad).is_err(), "the checker missed {what}");
    }
    // Slip a hair above the threshold cuts drive by a hair: a fall to 0 is far below the cut
    // goal. The old rule (any fall at all while slip > threshold) let this through.
    let mut bad = ticks.clone();
    let lim = Limits::of(b);
    bad[steady].out.inputs.slip_ratio = lim.slip_threshold + 1e-15;
    bad[steady].cmd.throttle_pct = 0.0;
    assert!(
        check_ticks(b, &bad).is_err(),
        "the checker let a non-cut drop at once"
    );
}

#[test]
fn the_shutdown_frame_is_the_safe_command_and_keeps_the_alive_counter() {
    // ControlLoop::safe_frame is the last frame imcd sends: it must say throttle 0, the safe
    // brake, ACTIVE 0, with the next alive counter of the ACTUATOR_CMD stream.
    for which in [SHIPPED, RIG] {
        let b = built(which);
        let mut rig = engaged(b, V0_MPS + 1.0, 2.0);
        let last = rig.step().out.actuator;
        let codec = b
            .dbc
            .message(&b.cfg.bus.messages.actuator)
            .expect("ACTUATOR_CMD");
        let mut v = vec![0.0; codec.signals().len()];
        let info_last = codec.decode(&last, &mut v).expect("a valid frame");
        let safe = rig.lp.safe_frame();
        let info = codec.decode(&safe, &mut v).expect("a valid frame");
        let get = |name: &str| v[codec.signal_index(name).expect(name)];
        assert_eq!(get("THROTTLE_PCT"), 0.0, "{which}");
        assert!(
            (get("BRAKE_PCT") - b.cfg.safety.safe_brake_pct).abs() <= PCT_QUANTUM,
            "{which}"
        );
        assert_eq!(get("ACTIVE"), 0.0, "{which}");
        let next = codec.next_counter(info_last.counter.expect("a counter"));
        assert_eq!(info.counter, Some(next), "{which}");
    }
}
