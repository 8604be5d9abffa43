//! The encode paths of [`ControlLoop`] when the DBC cannot carry what the loop sends: a
//! codec swapped in after construction stands for a DBC mismatch that got past the start-up
//! checks, so the run-time handling is tested on its own.

use std::path::Path;

use super::*;
use crate::daemon::config::{load_from, Overrides};
use crate::daemon::setup::prepare;

const PERIOD_NS: u64 = 10_000_000;
/// Speed the scripted sensors report, m/s (the vehicle does not move: the error stays).
const SPEED_MPS: f64 = 20.0;

struct Rig {
    lp: ControlLoop,
    dbc: Dbc,
    t_ns: u64,
    k: u64,
    counters: [u8; 3],
    request: f64,
    set_speed_mps: f64,
    /// Step with `command` + `complete` instead of `tick`.
    split: bool,
}

fn rig() -> Rig {
    rig_with(&[])
}

/// The shipped config with `env` as extra `IMCD_...` overrides.
fn rig_with(env: &[(&str, &str)]) -> Rig {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut vars = vec![(
        "IMCD_BUS__DBC_PATH".to_string(),
        format!("{root}/dbc/imcd.dbc"),
    )];
    vars.extend(env.iter().map(|(k, v)| (k.to_string(), v.to_string())));
    let cfg = load_from(
        Path::new(&format!("{root}/systemd/imcd.toml")),
        vars,
        &Overrides::default(),
    )
    .expect("shipped config");
    let prepared = prepare(&cfg).expect("shipped design");
    let dbc = Dbc::from_file(&cfg.bus.dbc_path).expect("shipped DBC");
    let lp = ControlLoop::new(&dbc, &prepared.structures, &prepared.setup).expect("loop");
    Rig {
        lp,
        dbc,
        t_ns: 1_000_000_000,
        k: 0,
        counters: [0; 3],
        request: signals::request::NONE,
        set_speed_mps: 0.0,
        split: false,
    }
}

impl Rig {
    fn send(&mut self, slot: usize, message: &str, values: &[(&str, f64)]) {
        let frame = self
            .dbc
            .encode_named(message, values, self.counters[slot])
            .expect("sensor frame");
        self.counters[slot] = self
            .dbc
            .message(message)
            .expect("message")
            .next_counter(self.counters[slot]);
        self.lp.on_frame(&Received {
            frame,
            t_ns: self.t_ns,
        });
    }

    /// One period: sensor frames, a cruise frame every 100 ms, then the tick.
    fn step(&mut self) -> TickOutput {
        let v = SPEED_MPS;
        self.send(
            0,
            "WHEEL_SPEEDS",
            &[
                ("WHEEL_SPEED_FL", v),
                ("WHEEL_SPEED_FR", v),
                ("WHEEL_SPEED_RL", v),
                ("WHEEL_SPEED_RR", v),
            ],
        );
        self.send(
            1,
            "VEHICLE_DYNAMICS",
            &[
                ("BRAKE_PRESSED", 0.0),
                ("VEHICLE_SPEED", v),
                ("SLIP_RATIO", 0.0),
                ("LONG_ACCEL", 0.0),
            ],
        );
        if self.k.is_multiple_of(10) {
            let (request, set) = (self.request, self.set_speed_mps);
            self.send(
                2,
                "CRUISE_CMD",
                &[("REQUEST", request), ("STRUCTURE", 1.0), ("SET_SPEED", set)],
            );
        }
        let out = if self.split {
            // As the run-time thread does: the command first, the rest after it was sent.
            let c = self.lp.command(self.t_ns, LoopHealth::OK);
            let actuator = c.actuator;
            let out = self.lp.complete(c);
            assert_eq!(out.actuator, actuator, "complete() changed the command");
            out
        } else {
            self.lp.tick(self.t_ns, LoopHealth::OK)
        };
        self.t_ns += PERIOD_NS;
        self.k += 1;
        out
    }

    /// Runs until Active (engage at `set_speed_mps`); panics if it never engages.
    fn engage(&mut self, set_speed_mps: f64) {
        for _ in 0..50 {
            self.step();
        }
        self.request = signals::request::ENGAGE;
        self.set_speed_mps = set_speed_mps;
        for _ in 0..30 {
            if self.step().safety.state == State::Active {
                return;
            }
        }
        panic!("never engaged");
    }

    fn decode(&self, frame: &Frame) -> (String, Vec<(String, f64)>) {
        let (name, values) = self.dbc.decode_named(frame).expect("decodes");
        (
            name.to_string(),
            values
                .into_iter()
                .map(|(s, v)| (s.to_string(), v))
                .collect(),
        )
    }
}

fn value(values: &[(String, f64)], signal: &str) -> f64 {
    values
        .iter()
        .find(|(s, _)| s == signal)
        .map(|(_, v)| *v)
        .expect("signal")
}

/// THROTTLE_PCT narrowed to [0, 10] while `safety.throttle_max_pct = 60`.
fn narrow_throttle(lp: &mut ControlLoop) {
    let i = lp.i_throttle;
    lp.actuator.codec.signals[i].range = Some((0.0, 10.0));
}

#[test]
fn an_actuator_encode_failure_is_a_config_fault_with_the_safe_command() {
    let mut r = rig();
    narrow_throttle(&mut r.lp);
    r.engage(SPEED_MPS + 5.0);
    assert_eq!(r.lp.actuator_encode_failures(), 0, "nothing failed yet");
    // The controller asks for ever more throttle (the vehicle does not move); the envelope's
    // rate limit passes 10 % after about 20 ticks.
    let mut failed_at = None;
    let mut outs = Vec::new();
    for k in 0..200 {
        let out = r.step();
        if failed_at.is_none() && out.safety.command.throttle_pct > 10.0 {
            failed_at = Some(k);
        }
        outs.push(out);
        if failed_at.is_some_and(|f| k >= f + 5) {
            break;
        }
    }
    let f = failed_at.expect("the command passes the DBC's 10 %");
    let (name, sent) = r.decode(&outs[f].actuator);
    assert_eq!(name, "ACTUATOR_CMD");
    // What was sent is the safe command (throttle 0, safe brake 0, not active) ...
    assert_eq!(value(&sent, "ACTIVE"), 0.0);
    assert_eq!(value(&sent, "THROTTLE_PCT"), 0.0);
    assert_eq!(value(&sent, "BRAKE_PCT"), 0.0);
    // ... and from the next tick on the supervisor says so: Fault, with the CONFIG bit.
    for out in &outs[f + 1..] {
        assert_eq!(out.safety.state, State::Fault, "state after the failure");
        assert!(
            out.safety.latched_faults.contains(FaultBits::CONFIG),
            "CONFIG latched: {}",
            out.safety.latched_faults
        );
        let (_, v) = r.decode(&out.actuator);
        assert_eq!(value(&v, "ACTIVE"), 0.0);
        assert_eq!(value(&v, "THROTTLE_PCT"), 0.0);
    }
    // The alive counter runs on through the failure (no frame is resent with an old counter).
    let counters: Vec<f64> = outs[f - 1..f + 2]
        .iter()
        .map(|o| value(&r.decode(&o.actuator).1, "COUNTER"))
        .collect();
    assert_eq!(counters[1], (counters[0] + 1.0) % 16.0, "{counters:?}");
    assert_eq!(counters[2], (counters[1] + 1.0) % 16.0, "{counters:?}");
    // Exactly one: from the next tick the supervisor is in Fault and sends the safe command,
    // which encodes.
    assert_eq!(r.lp.actuator_encode_failures(), 1);
    // A fault that never clears: re-engaging is refused.
    r.request = signals::request::NONE;
    for _ in 0..20 {
        r.step();
    }
    r.request = signals::request::ENGAGE;
    for _ in 0..30 {
        assert_ne!(r.step().safety.state, State::Active, "re-engaged");
    }
}

#[test]
fn a_status_encode_failure_sends_no_frame_in_its_place() {
    let mut r = rig();
    // SPEED_ERROR is 10 bits signed at 0.02 m/s (+-10.24 m/s); a range wider than that
    // lets the saturation pass values the field cannot hold.
    let i = r.lp.i_error;
    r.lp.status.codec.signals[i].range = Some((-100.0, 100.0));
    r.engage(SPEED_MPS + 15.0);
    let status_id = r.dbc.message("IMCD_STATUS").expect("status").id();
    let failures_before = r.lp.status_encode_failures();
    let mut seen = 0;
    for _ in 0..100 {
        let out = r.step();
        assert_eq!(
            out.safety.state,
            State::Active,
            "telemetry never faults the loop"
        );
        if let Some(f) = out.status {
            assert_eq!(f.id(), status_id, "a status slot carried {:#x}", f.id());
            seen += 1;
        }
    }
    assert_eq!(
        seen, 0,
        "no status frame while SPEED_ERROR cannot be encoded"
    );
    // One per 100 ms status period: 10 in the 100 ticks of 10 ms.
    assert_eq!(r.lp.status_encode_failures() - failures_before, 10);
}

/// The shutdown release ticks only until the envelope's command is the safe command. With a
/// hold brake the safe command is not the all-zero command, so a loop that never engaged
/// (already sending the safe command) must stop at once rather than tick out its bound.
#[test]
fn the_release_at_shutdown_stops_once_the_command_is_safe() {
    let mut r = rig_with(&[("IMCD_SAFETY__SAFE_BRAKE_PCT", "5")]);
    for _ in 0..50 {
        r.step();
    }
    let safe = r.lp.safe_command();
    assert_eq!(
        (safe.throttle_pct, safe.brake_pct, safe.active),
        (0.0, 5.0, false)
    );
    assert_eq!(r.lp.last_command(), safe, "Standby sends the safe command");
    let ticks = crate::daemon::safe_stop::release(&mut r.lp, PERIOD_NS, 5, |lp, t_ns| {
        lp.tick(t_ns, LoopHealth::OK);
    });
    assert_eq!(ticks, 0, "ticked although the command was already safe");
}

// The run-time thread's split tick (command, send, complete): `complete` never changes the
// command already sent (the rig checks it each step), the loop stays Active, and `complete` is
// what advances the controller. With the set speed as a step and the sensors fixed, `r` and `y`
// are the same every period, so the command moves only because the controller's state does
// (a `complete` that dropped the update would send the same command every period).
#[test]
fn the_split_tick_keeps_the_sent_command_and_advances_the_controller() {
    let mut split = rig_with(&[("IMCD_SETPOINT__PROFILE", "step")]);
    split.split = true;
    split.engage(22.0);
    let mut throttles = Vec::new();
    for k in 0..200 {
        let out = split.step();
        assert_eq!(out.safety.state, State::Active, "step {k}");
        let (_, v) = split.decode(&out.actuator);
        throttles.push(v.iter().find(|(n, _)| n == "THROTTLE_PCT").unwrap().1);
    }
    let moved = throttles.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(
        moved > 100,
        "the command moved in {moved} of 199 periods: {throttles:?}"
    );
}

// A second `command` before the first one's `complete` would lose the controller's update of
// that period: debug builds stop on it.
#[test]
#[cfg(debug_assertions)]
#[should_panic(expected = "command() twice without complete()")]
fn a_command_without_its_complete_is_caught() {
    let mut r = rig();
    let _first = r.lp.command(r.t_ns, LoopHealth::OK);
    let _second = r.lp.command(r.t_ns + PERIOD_NS, LoopHealth::OK);
}
