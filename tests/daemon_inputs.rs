//! The daemon's input handling: the driver's cancel and brake survive a frame lost before them
//! (the counter check) and a release within the same tick; IMCD_STATUS reports the worst
//! lateness of its period; a wall-clock step while a frame is in flight never makes an input
//! stale; and `bus.speed_source` picks both the controlled speed and the frame the
//! frame-triggered loop steps on.
//!
//! Frames are built with the repository's DBC and fed to [`BusInputs`] / [`ControlLoop`] with a
//! hand-driven clock: no bus, no wall time.

use std::path::Path;
use std::process::Command;

use imcd::can::{Dbc, Frame, Received};
use imcd::daemon::bus_inputs::{BusInputs, FrameRole, InputSetup, SpeedSource};
use imcd::daemon::clock::RxTimeline;
use imcd::daemon::config::{load_from, Config, ConfigError, Overrides};
use imcd::daemon::control_loop::{ControlLoop, LoopHealth, TickOutput};
use imcd::daemon::setup::{loop_setup, prepare};
use imcd::safety::{InputValidity, State};

const MS: u64 = 1_000_000;
/// Loop period of the shipped config (100 Hz), ns.
const PERIOD_NS: u64 = 10 * MS;
/// Time of tick 0 (not zero, so no edge case hides there).
const T0_NS: u64 = 1_000_000_000;
const NONE: f64 = 0.0;
const ENGAGE: f64 = 1.0;
const CANCEL: f64 = 2.0;
/// The speed the scripted vehicle drives at, m/s.
const V_MPS: f64 = 20.0;

fn path(rel: &str) -> String {
    format!("{}/{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn dbc() -> Dbc {
    Dbc::from_file(path("dbc/imcd.dbc")).expect("the shipped DBC loads")
}

fn load_toml(toml: &str, env: &[(&str, &str)]) -> Result<Config, ConfigError> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    std::fs::write(&p, toml).unwrap();
    load_from(
        &p,
        env.iter().map(|(k, v)| (k.to_string(), v.to_string())),
        &Overrides::default(),
    )
}

fn shipped() -> Config {
    load_from(
        Path::new(&path("systemd/imcd.toml")),
        std::iter::empty(),
        &Overrides::default(),
    )
    .expect("the shipped config loads")
}

/// The senders of the three consumed messages, each with its own alive counter.
struct Senders {
    dbc: Dbc,
    c_wheels: u8,
    c_dyn: u8,
    c_cruise: u8,
}

impl Senders {
    fn new() -> Self {
        Senders {
            dbc: dbc(),
            c_wheels: 0,
            c_dyn: 0,
            c_cruise: 0,
        }
    }

    fn next(c: &mut u8) -> u8 {
        let v = *c;
        *c = (*c + 1) % 16;
        v
    }

    fn wheels(&mut self, v_mps: f64) -> Frame {
        let c = Self::next(&mut self.c_wheels);
        self.dbc
            .message("WHEEL_SPEEDS")
            .unwrap()
            .encode_named(
                &[
                    ("WHEEL_SPEED_FL", v_mps),
                    ("WHEEL_SPEED_FR", v_mps),
                    ("WHEEL_SPEED_RL", v_mps + 0.2),
                    ("WHEEL_SPEED_RR", v_mps + 0.2),
                ],
                c,
            )
            .unwrap()
    }

    fn dynamics(&mut self, v_mps: f64, brake: bool) -> Frame {
        let c = Self::next(&mut self.c_dyn);
        self.dbc
            .message("VEHICLE_DYNAMICS")
            .unwrap()
            .encode_named(
                &[
                    ("VEHICLE_SPEED", v_mps),
                    ("SLIP_RATIO", 0.0),
                    ("LONG_ACCEL", 0.0),
                    ("BRAKE_PRESSED", f64::from(u8::from(brake))),
                ],
                c,
            )
            .unwrap()
    }

    fn cruise(&mut self, request: f64, set_mps: f64) -> Frame {
        let c = Self::next(&mut self.c_cruise);
        self.dbc
            .message("CRUISE_CMD")
            .unwrap()
            .encode_named(
                &[
                    ("REQUEST", request),
                    ("STRUCTURE", 1.0),
                    ("SET_SPEED", set_mps),
                ],
                c,
            )
            .unwrap()
    }

    /// The next cruise frame is lost on the way (its counter value is skipped).
    fn lose_cruise_frame(&mut self) {
        Self::next(&mut self.c_cruise);
    }

    /// The next dynamics frame is lost on the way.
    fn lose_dynamics_frame(&mut self) {
        Self::next(&mut self.c_dyn);
    }
}

fn rx(frame: Frame, t_ns: u64) -> Received {
    Received { frame, t_ns }
}

fn t(k: u64) -> u64 {
    T0_NS + k * PERIOD_NS
}

fn input_setup(source: SpeedSource) -> InputSetup {
    InputSetup {
        speed_source: source,
        ..loop_setup(&shipped()).inputs
    }
}

/// Bus inputs fed one second of healthy traffic (wheel speeds and dynamics every period, cruise
/// NONE every 10), ticked each period; returns the next tick's index.
fn healthy_inputs(s: &mut Senders, source: SpeedSource) -> (BusInputs, u64) {
    let mut inputs = BusInputs::new(&s.dbc, &input_setup(source)).unwrap();
    for k in 0..100 {
        inputs.on_frame(&rx(s.wheels(V_MPS), t(k) - MS));
        inputs.on_frame(&rx(s.dynamics(V_MPS, false), t(k) - MS));
        if k % 10 == 0 {
            inputs.on_frame(&rx(s.cruise(NONE, 21.0), t(k) - 2 * MS));
        }
        let snap = inputs.snapshot(t(k));
        if k >= 20 {
            assert!(
                (snap.validity == InputValidity::OK),
                "tick {k}: {:?}",
                snap.validity
            );
            assert!(!snap.cancel_request && !snap.brake_pedal);
        }
    }
    (inputs, 100)
}

/// One period of wheel speeds and dynamics (brake released) at tick `k`.
fn feed_speed(inputs: &mut BusInputs, s: &mut Senders, k: u64) {
    inputs.on_frame(&rx(s.wheels(V_MPS), t(k) - MS));
    inputs.on_frame(&rx(s.dynamics(V_MPS, false), t(k) - MS));
}

// ---------------------------------------------------------------------------------------
// Cancel and brake
// ---------------------------------------------------------------------------------------

#[test]
fn a_cancel_frame_after_a_lost_frame_still_cancels() {
    let mut s = Senders::new();
    let (mut inputs, k) = healthy_inputs(&mut s, SpeedSource::VehicleSpeed);
    // The cruise frame before the cancel is lost: the cancel frame's counter jumps by 2. Its CRC
    // is good, so what it says is what the driver pressed.
    s.lose_cruise_frame();
    feed_speed(&mut inputs, &mut s, k);
    inputs.on_frame(&rx(s.cruise(CANCEL, 21.0), t(k) - 2 * MS));
    let snap = inputs.snapshot(t(k));
    assert!(snap.cancel_request, "the cancel after a lost frame is lost");
    assert!(
        (snap.validity == InputValidity::OK),
        "one skip is tolerated"
    );
    // A later good NONE frame ends it.
    feed_speed(&mut inputs, &mut s, k + 1);
    inputs.on_frame(&rx(s.cruise(NONE, 21.0), t(k + 1) - 2 * MS));
    assert!(!inputs.snapshot(t(k + 1)).cancel_request);
}

#[test]
fn a_repeated_cancel_frame_still_cancels() {
    // A sender stuck on one counter value keeps saying CANCEL: a repeat is an error of the
    // stream, but a CRC-good cancel is still the driver's (cancelling is the safe direction).
    let mut s = Senders::new();
    let (mut inputs, k) = healthy_inputs(&mut s, SpeedSource::VehicleSpeed);
    s.c_cruise = (s.c_cruise + 15) % 16;
    feed_speed(&mut inputs, &mut s, k);
    inputs.on_frame(&rx(s.cruise(CANCEL, 21.0), t(k) - 2 * MS));
    assert!(inputs.snapshot(t(k)).cancel_request);
}

#[test]
fn a_cancel_released_within_one_tick_still_cancels() {
    let mut s = Senders::new();
    let (mut inputs, k) = healthy_inputs(&mut s, SpeedSource::VehicleSpeed);
    // CANCEL and then NONE (an event frame and the next) both arrive before the tick.
    feed_speed(&mut inputs, &mut s, k);
    inputs.on_frame(&rx(s.cruise(CANCEL, 21.0), t(k) - 6 * MS));
    inputs.on_frame(&rx(s.cruise(NONE, 21.0), t(k) - 3 * MS));
    assert!(
        inputs.snapshot(t(k)).cancel_request,
        "cancel is an edge: its release in the same tick must not hide it"
    );
    feed_speed(&mut inputs, &mut s, k + 1);
    assert!(
        !inputs.snapshot(t(k + 1)).cancel_request,
        "the edge is consumed by one tick"
    );
}

#[test]
fn a_crc_bad_cancel_and_a_counter_bad_engage_do_nothing() {
    let mut s = Senders::new();
    let (mut inputs, k) = healthy_inputs(&mut s, SpeedSource::VehicleSpeed);
    // A corrupted frame says nothing trustworthy, not even CANCEL.
    let mut bad = s.cruise(CANCEL, 21.0);
    bad.data_mut()[0] ^= 0x55;
    feed_speed(&mut inputs, &mut s, k);
    inputs.on_frame(&rx(bad, t(k) - 2 * MS));
    assert!(!inputs.snapshot(t(k)).cancel_request);
    // Engaging needs a fully good frame: a skipped counter before it is not good enough.
    s.lose_cruise_frame();
    feed_speed(&mut inputs, &mut s, k + 1);
    inputs.on_frame(&rx(s.cruise(ENGAGE, 21.0), t(k + 1) - 2 * MS));
    assert_eq!(inputs.snapshot(t(k + 1)).engage_request, None);
}

#[test]
fn a_brake_press_after_a_lost_frame_is_seen() {
    let mut s = Senders::new();
    let (mut inputs, k) = healthy_inputs(&mut s, SpeedSource::VehicleSpeed);
    s.lose_dynamics_frame();
    inputs.on_frame(&rx(s.wheels(V_MPS), t(k) - MS));
    inputs.on_frame(&rx(s.dynamics(V_MPS, true), t(k) - MS));
    assert!(
        inputs.snapshot(t(k)).brake_pedal,
        "the brake press after a lost frame is lost"
    );
}

#[test]
fn a_brake_tap_within_one_tick_is_seen() {
    let mut s = Senders::new();
    let (mut inputs, k) = healthy_inputs(&mut s, SpeedSource::VehicleSpeed);
    inputs.on_frame(&rx(s.dynamics(V_MPS, true), t(k) - 6 * MS));
    inputs.on_frame(&rx(s.dynamics(V_MPS, false), t(k) - 3 * MS));
    inputs.on_frame(&rx(s.wheels(V_MPS), t(k) - MS));
    assert!(inputs.snapshot(t(k)).brake_pedal);
    feed_speed(&mut inputs, &mut s, k + 1);
    assert!(!inputs.snapshot(t(k + 1)).brake_pedal);
}

/// The shipped config's loop, fed healthy traffic until Standby, then engaged at 21 m/s.
struct Engaged {
    lp: ControlLoop,
    s: Senders,
    k: u64,
}

impl Engaged {
    fn new() -> Engaged {
        let cfg = shipped();
        let prepared = prepare(&cfg).unwrap();
        let s = Senders::new();
        let lp = ControlLoop::new(&s.dbc, &prepared.structures, &prepared.setup).unwrap();
        let mut e = Engaged { lp, s, k: 0 };
        for _ in 0..30 {
            e.tick(&[], LoopHealth::OK);
        }
        assert_eq!(e.lp.state(), State::Standby);
        let out = e.tick(&[(ENGAGE, 0)], LoopHealth::OK);
        assert_eq!(out.safety.state, State::Active);
        for _ in 0..20 {
            assert_eq!(e.tick(&[], LoopHealth::OK).safety.state, State::Active);
        }
        e
    }

    /// One period: speed frames, the given cruise frames (request, frames lost before it),
    /// then the tick. Cruise NONE every 10 periods when none is given.
    fn tick(&mut self, cruise: &[(f64, u8)], health: LoopHealth) -> TickOutput {
        let k = self.k;
        self.k += 1;
        let w = self.s.wheels(V_MPS);
        let d = self.s.dynamics(V_MPS, false);
        self.lp.on_frame(&rx(w, t(k) - MS));
        self.lp.on_frame(&rx(d, t(k) - MS));
        if cruise.is_empty() && k.is_multiple_of(10) {
            let f = self.s.cruise(NONE, 21.0);
            self.lp.on_frame(&rx(f, t(k) - 5 * MS));
        }
        for (i, &(request, lost)) in cruise.iter().enumerate() {
            for _ in 0..lost {
                self.s.lose_cruise_frame();
            }
            let f = self.s.cruise(request, 21.0);
            self.lp.on_frame(&rx(f, t(k) - 5 * MS + i as u64 * MS));
        }
        self.lp.tick(t(k), health)
    }
}

#[test]
fn the_loop_disengages_on_a_cancel_after_a_lost_frame() {
    let mut e = Engaged::new();
    let out = e.tick(&[(CANCEL, 1)], LoopHealth::OK);
    assert_ne!(out.safety.state, State::Active, "still Active after CANCEL");
    assert!(!out.safety.command.active);
}

#[test]
fn the_loop_disengages_on_a_cancel_released_within_one_tick() {
    let mut e = Engaged::new();
    let out = e.tick(&[(CANCEL, 0), (NONE, 0)], LoopHealth::OK);
    assert_ne!(out.safety.state, State::Active, "still Active after CANCEL");
}

// ---------------------------------------------------------------------------------------
// IMCD_STATUS lateness
// ---------------------------------------------------------------------------------------

fn status_lateness_us(dbc: &Dbc, f: &Frame) -> f64 {
    dbc.message("IMCD_STATUS")
        .unwrap()
        .decode_named(f)
        .unwrap()
        .into_iter()
        .find(|(n, _)| *n == "LOOP_LATENESS_US")
        .unwrap()
        .1
}

#[test]
fn status_lateness_is_the_worst_of_the_status_period() {
    let mut e = Engaged::new();
    let dbc = dbc();
    let late = |us: f64| LoopHealth {
        lateness_us: us,
        ..LoopHealth::OK
    };
    // Run to the next status frame, so a full period follows.
    while e.tick(&[], late(0.0)).status.is_none() {}
    // One late wake-up (2 ms) in the middle of the period, 100 us otherwise.
    let mut reported = Vec::new();
    for i in 0..30 {
        let us = if i == 4 { 2000.0 } else { 100.0 };
        if let Some(f) = e.tick(&[], late(us)).status {
            reported.push(status_lateness_us(&dbc, &f));
        }
    }
    assert_eq!(reported.len(), 3, "a status frame every 10 ticks");
    assert_eq!(
        reported[0], 2000.0,
        "the worst of the period, not the status tick's"
    );
    assert_eq!(reported[1], 100.0, "the worst is reset with each frame");
    assert_eq!(reported[2], 100.0);
}

// ---------------------------------------------------------------------------------------
// Wall-clock steps
// ---------------------------------------------------------------------------------------

#[test]
fn a_forward_wall_clock_step_while_a_frame_is_in_flight_keeps_inputs_valid() {
    let dbc = dbc();
    let mut s = Senders::new();
    let mut inputs = BusInputs::new(&dbc, &input_setup(SpeedSource::VehicleSpeed)).unwrap();
    let timeline = RxTimeline::new();
    const REAL0: u64 = 1_790_000_000 * 1_000_000_000;
    // Realtime = REAL0 + mono - T0, until the wall clock jumps 10 min forward at tick 60.
    let step_ns = 600_000 * MS;
    for k in 0..120u64 {
        let stamp_mono = t(k) - 2 * MS;
        let read_mono = t(k) - MS;
        let real = |mono: u64| REAL0 + mono - T0_NS + if k >= 60 { step_ns } else { 0 };
        // At tick 60 the frames were stamped before the step and read after it.
        let stamp_real = if k == 60 {
            REAL0 + stamp_mono - T0_NS
        } else {
            real(stamp_mono)
        };
        let t_ns = timeline.convert(stamp_real, real(read_mono), read_mono);
        inputs.on_frame(&rx(s.wheels(V_MPS), t_ns));
        inputs.on_frame(&rx(s.dynamics(V_MPS, false), t_ns));
        if k % 10 == 0 {
            inputs.on_frame(&rx(s.cruise(NONE, 21.0), t_ns));
        }
        let snap = inputs.snapshot(t(k));
        if k >= 20 {
            assert!(
                (snap.validity == InputValidity::OK),
                "tick {k}: {:?}",
                snap.validity
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// bus.speed_source
// ---------------------------------------------------------------------------------------

#[test]
fn speed_source_defaults_to_vehicle_speed_and_the_trigger_is_its_frame() {
    let cfg = load_toml("", &[]).unwrap();
    assert_eq!(cfg.bus.speed_source, SpeedSource::VehicleSpeed);
    let setup = loop_setup(&cfg);
    assert_eq!(setup.inputs.speed_source, SpeedSource::VehicleSpeed);
    let inputs = BusInputs::new(&dbc(), &setup.inputs).unwrap();
    assert!(inputs.is_trigger(FrameRole::VehicleDynamics));
    assert!(!inputs.is_trigger(FrameRole::WheelSpeeds));
    assert!(!inputs.is_trigger(FrameRole::Cruise));
    assert_eq!(shipped().bus.speed_source, SpeedSource::VehicleSpeed);
}

#[test]
fn only_an_intact_speed_source_frame_steps_the_frame_triggered_loop() {
    // A frame that fails a receive check carries no new measurement: ticking on it would let
    // a faulty or foreign node set the loop's rate.
    let mut s = Senders::new();
    let (mut inputs, k) = healthy_inputs(&mut s, SpeedSource::VehicleSpeed);
    let good = s.dynamics(V_MPS, false);
    let role = inputs.on_frame(&rx(good, t(k)));
    assert!(
        inputs.steps_loop(role),
        "an intact trigger frame steps the loop"
    );
    let mut bad_crc = s.dynamics(V_MPS, false);
    bad_crc.data_mut()[0] ^= 0x55;
    let role = inputs.on_frame(&rx(bad_crc, t(k + 1)));
    assert_eq!(role, FrameRole::VehicleDynamics);
    assert!(
        !inputs.steps_loop(role),
        "a bad-CRC trigger frame must not step the loop"
    );
    // The corrupted frame's counter was not trusted, so the next good one is judged a skip;
    // the one after it is intact again.
    inputs.on_frame(&rx(s.dynamics(V_MPS, false), t(k + 2)));
    let role = inputs.on_frame(&rx(s.dynamics(V_MPS, false), t(k + 2) + MS));
    assert!(inputs.steps_loop(role));
    // A repeated counter (a duplicate) and a skipped one are not new measurements either.
    let dup = s.dynamics(V_MPS, false);
    inputs.on_frame(&rx(dup, t(k + 3)));
    let role = inputs.on_frame(&rx(dup, t(k + 3) + MS));
    assert!(
        !inputs.steps_loop(role),
        "a repeated counter must not step the loop"
    );
    s.lose_dynamics_frame();
    let role = inputs.on_frame(&rx(s.dynamics(V_MPS, false), t(k + 5)));
    assert!(
        !inputs.steps_loop(role),
        "a skipped counter must not step the loop"
    );
    // Other messages never step it, intact or not.
    let role = inputs.on_frame(&rx(s.wheels(V_MPS), t(k + 6)));
    assert!(!inputs.steps_loop(role));
}

#[test]
fn speed_source_wheel_mean_controls_the_wheel_mean_and_triggers_on_wheel_speeds() {
    for cfg in [
        load_toml("[bus]\nspeed_source = \"wheel_mean\"\n", &[]).unwrap(),
        load_toml("", &[("IMCD_BUS__SPEED_SOURCE", "wheel_mean")]).unwrap(),
    ] {
        assert_eq!(cfg.bus.speed_source, SpeedSource::WheelMean);
        let setup = loop_setup(&cfg);
        assert_eq!(setup.inputs.speed_source, SpeedSource::WheelMean);
        let mut s = Senders::new();
        let mut inputs = BusInputs::new(&s.dbc, &setup.inputs).unwrap();
        assert!(inputs.is_trigger(FrameRole::WheelSpeeds));
        assert!(!inputs.is_trigger(FrameRole::VehicleDynamics));
        // Wheels at 20, 20, 20.2, 20.2 m/s; VEHICLE_SPEED says 25.
        let w = s.wheels(V_MPS);
        let d = s.dynamics(25.0, false);
        assert_eq!(inputs.on_frame(&rx(w, t(0))), FrameRole::WheelSpeeds);
        inputs.on_frame(&rx(d, t(0)));
        let speed = inputs.snapshot(t(0)).speed_mps;
        assert!((speed - 20.1).abs() < 1e-9, "{speed}");
    }
}

#[test]
fn a_bad_speed_source_is_a_one_line_error_exit_78() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    std::fs::write(&p, "[bus]\ninterface = \"vcan0\"\nspeed_source = \"gps\"\n").unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_imcd"));
    for (k, _) in std::env::vars() {
        if k.to_ascii_uppercase().starts_with("IMCD_") {
            cmd.env_remove(k);
        }
    }
    let out = cmd
        .arg("--check-config")
        .arg("--config")
        .arg(&p)
        .env("IMCD_BUS__DBC_PATH", path("dbc/imcd.dbc"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(78), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr:?}");
    for e in [
        "c.toml:3:",
        "bus.speed_source",
        "gps",
        "vehicle_speed",
        "wheel_mean",
    ] {
        assert!(stderr.contains(e), "{e:?} not in {stderr:?}");
    }
}

#[test]
fn the_shipped_config_and_readme_name_the_speed_source_and_its_trigger() {
    let toml = std::fs::read_to_string(path("systemd/imcd.toml")).unwrap();
    assert!(
        toml.contains("\nspeed_source = \"vehicle_speed\"\n"),
        "{toml}"
    );
    let cfg = load_toml("", &[]).unwrap();
    assert!(cfg.to_toml().contains("speed_source = \"vehicle_speed\""));
    // The docs must not name a fixed trigger frame: it is the speed source's.
    let readme = std::fs::read_to_string(path("README.md")).unwrap();
    assert!(
        readme.contains("bus.speed_source"),
        "README documents the key"
    );
    for (name, text) in [("systemd/imcd.toml", &toml), ("README.md", &readme)] {
        assert!(
            !text.contains("woken by the wheel-speed frame")
                && !text.contains("steps on each VEHICLE_DYNAMICS frame instead"),
            "{name} names a fixed trigger frame"
        );
    }
}
