//! One control period, pure: the bus inputs, the IMC controller and the safety envelope in the
//! order that keeps them honest. The run-time thread (timer- or frame-triggered), the
//! in-memory integration tests and `imcctl replay` all drive this same type with their own
//! notion of time, so what is tested and replayed is what runs.
//!
//! Per tick:
//! 1. [`BusInputs::snapshot`]: latest good values, validity, request edges.
//! 2. While Active, the controller computes a command in deviation form around the engagement
//!    point (speed y0, effort u0) toward the set speed the envelope accepted (as of the previous
//!    tick: a set-speed change takes effect one period later); otherwise it is not stepped. The
//!    cruise frame's SET_SPEED itself is never the target: a refused set speed, or one shown
//!    with REQUEST = none, must not move the vehicle.
//! 3. The envelope decides the state and the command actually sent.
//! 4. The controller is told that command (`commit`), or reset on the tick of engagement
//!    (bumpless: deviations are zero there).
//! 5. ACTUATOR_CMD every tick, IMCD_STATUS at the status period. Its FAULT_BITS are every bit
//!    seen since the previous status frame, so a fault that lasts one tick (a foreign frame, a
//!    CRC burst that then goes stale) is still reported.

use crate::can::{Dbc, EncodeError, Frame, MessageCodec, Received};
use crate::imc::{Controller, Design};
use crate::safety::{BusHealth, Command, Envelope, FaultBits, Inputs, Output, State};

use super::actuator::{ActuatorMap, RequestMap};
use super::bus_inputs::{BusInputs, FrameRole, InputSetup, InputSetupError, Snapshot};
use super::signals;

/// Loop health as the run-time thread measured it, passed in each tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopHealth {
    /// Overruns within the configured window are under the limit.
    pub healthy: bool,
    /// Skipped ticks since start.
    pub overruns_total: u64,
    /// This tick's wake-up lateness, us.
    pub lateness_us: f64,
    /// The bus interface state.
    pub bus: BusHealth,
    /// The loop's frames reach the bus (false after every frame was dropped for the
    /// run-time's tolerance: SEND_FAILED).
    pub send_ok: bool,
}

impl LoopHealth {
    /// A healthy loop on a healthy bus.
    pub const OK: LoopHealth = LoopHealth {
        healthy: true,
        overruns_total: 0,
        lateness_us: 0.0,
        bus: BusHealth::Ok,
        send_ok: true,
    };
}

/// What one tick produced.
#[derive(Clone, Copy, Debug)]
pub struct TickOutput {
    /// The ACTUATOR_CMD frame to send now.
    pub actuator: Frame,
    /// The IMCD_STATUS frame, when one is due.
    pub status: Option<Frame>,
    /// The envelope's decision.
    pub safety: Output,
    /// The inputs this tick saw.
    pub inputs: Snapshot,
    /// The controller's wish before the envelope, plant units (deviation added back).
    pub requested_effort: f64,
}

/// Why the loop could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The DBC lacks a message or signal the loop reads or writes.
    #[error(transparent)]
    Dbc(#[from] InputSetupError),
    /// The design could not be discretised.
    #[error(transparent)]
    Design(#[from] crate::imc::DesignError),
    /// The envelope's configuration is invalid.
    #[error(transparent)]
    Safety(#[from] crate::safety::SafetyConfigError),
    /// The all-zero (safe) command cannot be encoded with this DBC.
    #[error("ACTUATOR_CMD cannot carry the zero command: {0}")]
    Encode(String),
}

/// Everything the loop is built from.
#[derive(Clone, Debug)]
pub struct LoopSetup {
    /// Inputs: message names, staleness.
    pub inputs: InputSetup,
    /// ACTUATOR_CMD's name in the DBC.
    pub actuator_message: String,
    /// IMCD_STATUS's name in the DBC.
    pub status_message: String,
    /// Effort to percent.
    pub actuator: ActuatorMap,
    /// The envelope's limits (its `period_s` must be the loop period).
    pub envelope: crate::safety::EnvelopeConfig,
    /// IMCD_STATUS period, ns.
    pub status_period_ns: u64,
}

/// An encoder for one transmitted message: its codec, value slots and alive counter.
#[derive(Clone, Debug)]
struct Tx {
    codec: MessageCodec,
    values: Vec<f64>,
    counter: u8,
}

impl Tx {
    fn new(dbc: &Dbc, name: &str) -> Result<Tx, SetupError> {
        let codec = dbc
            .message(name)
            .ok_or_else(|| InputSetupError::NoMessage(name.to_string()))?
            .clone();
        let n = codec.signals().len();
        Ok(Tx {
            codec,
            values: vec![0.0; n],
            counter: 0,
        })
    }

    fn index(&self, signal: &'static str) -> Result<usize, SetupError> {
        let i = self
            .codec
            .signal_index(signal)
            .ok_or_else(|| InputSetupError::NoSignal {
                message: self.codec.name().to_string(),
                signal,
            })?;
        Ok(i)
    }

    fn encode(&mut self) -> Result<Frame, EncodeError> {
        let f = self.codec.encode(&self.values, self.counter)?;
        self.counter = self.codec.next_counter(self.counter);
        Ok(f)
    }

    /// Clamps `v` into the signal's DBC range: telemetry saturates instead of failing.
    fn set_saturating(&mut self, i: usize, v: f64) {
        let s = &self.codec.signals()[i];
        let (lo, hi) = s.range().unwrap_or_else(|| s.raw_span());
        self.values[i] = if v.is_finite() { v.clamp(lo, hi) } else { 0.0 };
    }
}

/// The control loop's state.
#[derive(Clone, Debug)]
pub struct ControlLoop {
    inputs: BusInputs,
    controller: Controller,
    envelope: Envelope,
    map: ActuatorMap,
    actuator: Tx,
    status: Tx,
    i_throttle: usize,
    i_brake: usize,
    i_active: usize,
    i_state: usize,
    i_faults: usize,
    i_overruns: usize,
    i_error: usize,
    i_lateness: usize,
    i_traction: usize,
    status_period_ns: u64,
    next_status_ns: Option<u64>,
    /// Fault bits seen since the last status frame or state change, whichever is later.
    status_faults: FaultBits,
    /// The set speed the envelope accepted, as of the last tick, m/s (None when not Active).
    set_speed_mps: Option<f64>,
    /// Engagement point: speed y0 (m/s) and effort u0 (plant units).
    y0: f64,
    u0: f64,
    computed: bool,
    /// A pre-encoded all-zero ACTUATOR_CMD, checked at construction.
    zero_frame: Frame,
    /// The daemon is stopping: every tick is a cancel, no engage is taken.
    stopping: bool,
}

impl ControlLoop {
    /// Builds the loop from the DBC, the design and the setup.
    pub fn new(dbc: &Dbc, design: &Design, setup: &LoopSetup) -> Result<ControlLoop, SetupError> {
        let inputs = BusInputs::new(dbc, &setup.inputs)?;
        let controller = Controller::new(design)?;
        let envelope = Envelope::new(setup.envelope)?;
        let mut actuator = Tx::new(dbc, &setup.actuator_message)?;
        let status = Tx::new(dbc, &setup.status_message)?;
        let zero_frame = actuator
            .codec
            .encode(&actuator.values, 0)
            .map_err(|e| SetupError::Encode(e.to_string()))?;
        actuator.counter = 0;
        Ok(ControlLoop {
            zero_frame,
            i_throttle: actuator.index(signals::THROTTLE_PCT)?,
            i_brake: actuator.index(signals::BRAKE_PCT)?,
            i_active: actuator.index(signals::ACTIVE)?,
            i_state: status.index(signals::STATE)?,
            i_faults: status.index(signals::FAULT_BITS)?,
            i_overruns: status.index(signals::LOOP_OVERRUNS)?,
            i_error: status.index(signals::SPEED_ERROR)?,
            i_lateness: status.index(signals::LOOP_LATENESS_US)?,
            i_traction: status.index(signals::TRACTION_REDUCTION_PCT)?,
            inputs,
            controller,
            envelope,
            map: setup.actuator,
            actuator,
            status,
            status_period_ns: setup.status_period_ns,
            next_status_ns: None,
            status_faults: FaultBits::EMPTY,
            set_speed_mps: None,
            y0: 0.0,
            u0: 0.0,
            computed: false,
            stopping: false,
        })
    }

    /// Takes a received frame into account (call for every frame, in arrival order).
    pub fn on_frame(&mut self, rx: &Received) -> FrameRole {
        self.inputs.on_frame(rx)
    }

    /// The inputs (for kernel filters and statistics).
    pub fn inputs(&self) -> &BusInputs {
        &self.inputs
    }

    /// The supervisor's state.
    pub fn state(&self) -> State {
        self.envelope.state()
    }

    /// From now on every tick is a cancel and no engage request is taken: on shutdown the
    /// envelope leaves Active and releases the brake along its ramp, as on a driver's cancel.
    pub fn begin_stop(&mut self) {
        self.stopping = true;
    }

    /// The command the last tick sent (the safe command before the first tick).
    pub fn last_command(&self) -> Command {
        self.envelope.last_command()
    }

    /// The safe command (throttle 0, the hold brake, not active).
    pub fn safe_command(&self) -> Command {
        self.envelope.safe_command()
    }

    /// The ACTUATOR_CMD frame carrying the safe command (for shutdown).
    pub fn safe_frame(&mut self) -> Frame {
        let safe = self.envelope.safe_command();
        self.encode_actuator(safe.throttle_pct, safe.brake_pct, false)
    }

    fn encode_actuator(&mut self, throttle: f64, brake: f64, active: bool) -> Frame {
        self.actuator.values[self.i_throttle] = throttle;
        self.actuator.values[self.i_brake] = brake;
        self.actuator.values[self.i_active] = if active { 1.0 } else { 0.0 };
        match self.actuator.encode() {
            Ok(f) => f,
            // The envelope keeps both within [0, max] <= 100 %, so this means the DBC's range is
            // narrower than the configured limits: send a zero command rather than nothing.
            Err(e) => {
                tracing::error!(error = %e, "ACTUATOR_CMD out of the DBC's range; sending zero");
                self.actuator.values[self.i_throttle] = 0.0;
                self.actuator.values[self.i_brake] = 0.0;
                self.actuator.values[self.i_active] = 0.0;
                match self.actuator.encode() {
                    Ok(f) => f,
                    // Zero is inside every sane range; a DBC where it is not cannot carry a
                    // safe command at all, which ControlLoop::new rejects.
                    Err(_) => self.zero_frame,
                }
            }
        }
    }

    /// Runs one control period at `now_ns` (ns, any monotonic origin).
    pub fn tick(&mut self, now_ns: u64, health: LoopHealth) -> TickOutput {
        let snap = self.inputs.snapshot(now_ns);
        let was_active = self.envelope.state() == State::Active;
        let mut requested_effort = 0.0;
        self.computed = false;
        if was_active {
            let set = self.set_speed_mps.unwrap_or(f64::NAN);
            let r = set - self.y0;
            let y = snap.speed_mps - self.y0;
            if r.is_finite() && y.is_finite() {
                requested_effort = self.u0 + self.controller.compute(r, y);
                self.computed = true;
            } else {
                requested_effort = f64::NAN;
            }
        }
        let inputs = Inputs {
            engage_request: snap.engage_request.filter(|_| !self.stopping),
            cancel_request: snap.cancel_request || self.stopping,
            brake_pedal: snap.brake_pedal,
            validity: snap.validity,
            bus: health.bus,
            loop_healthy: health.healthy,
            foreign_sender: snap.foreign_sender,
            config_ok: true,
            send_ok: health.send_ok,
            slip_ratio: snap.slip_ratio,
            measured_speed_mps: snap.speed_mps,
            requested: self.map.request(requested_effort),
        };
        let out = self.envelope.step(&inputs);
        self.set_speed_mps = out.set_speed_mps;
        // A status frame carries the bits seen since the previous status frame or the last state
        // change, whichever is later: so the first frame after engaging does not report the
        // missing inputs of the start-up (Off) phase as if they were current.
        if out.event.is_some() {
            self.status_faults = FaultBits::EMPTY;
        }
        self.status_faults |= out.fault_bits;
        let applied = self.map.effort_of(out.applied);
        if out.engaged_now {
            self.y0 = snap.speed_mps;
            self.u0 = applied;
            self.controller.reset();
        } else if self.computed && out.state == State::Active {
            self.controller.commit(applied - self.u0);
        }
        let actuator = self.encode_actuator(
            out.command.throttle_pct,
            out.command.brake_pct,
            out.command.active,
        );
        let status = self
            .status_due(now_ns)
            .then(|| self.encode_status(&out, &snap, health));
        TickOutput {
            actuator,
            status,
            safety: out,
            inputs: snap,
            requested_effort,
        }
    }

    fn status_due(&mut self, now_ns: u64) -> bool {
        let due = match self.next_status_ns {
            None => true,
            Some(t) => now_ns >= t,
        };
        if due {
            let base = self
                .next_status_ns
                .unwrap_or(now_ns)
                .max(now_ns.saturating_sub(self.status_period_ns));
            self.next_status_ns = Some(base + self.status_period_ns);
        }
        due
    }

    fn encode_status(&mut self, out: &Output, snap: &Snapshot, health: LoopHealth) -> Frame {
        let speed_error = out.set_speed_mps.map_or(0.0, |s| s - snap.speed_mps);
        let v = [
            (self.i_state, f64::from(out.state.code())),
            (
                self.i_faults,
                f64::from(std::mem::take(&mut self.status_faults).bits()),
            ),
            (self.i_overruns, health.overruns_total as f64),
            (self.i_error, speed_error),
            (self.i_lateness, health.lateness_us),
            (self.i_traction, out.traction_reduction_pct),
        ];
        for (i, x) in v {
            self.status.set_saturating(i, x);
        }
        match self.status.encode() {
            Ok(f) => f,
            // Every value was clamped into its range, so this cannot happen with a valid DBC;
            // the status is telemetry, so a safe command in its place harms nothing.
            Err(e) => {
                tracing::error!(error = %e, "IMCD_STATUS could not be encoded");
                self.safe_frame()
            }
        }
    }
}
