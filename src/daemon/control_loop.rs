//! One control period, pure: the bus inputs, the IMC controller and the safety envelope in the
//! order that keeps them honest. The run-time thread (timer- or frame-triggered), the
//! in-memory integration tests and `imcctl replay` all drive this same type with their own
//! notion of time, so what is tested and replayed is what runs.
//!
//! Per tick:
//! 1. [`BusInputs::snapshot`]: latest good values, validity, request edges.
//! 2. While Active, the running structure's controller computes a command in deviation form
//!    around the engagement point (speed y0, effort u0) toward the set speed the envelope
//!    accepted (as of the previous tick: a set-speed change takes effect one period later);
//!    otherwise it is not stepped. With `[setpoint] profile = "shaped"` the controller's
//!    reference is not the set speed itself but [`Shaper`]'s acceleration- and jerk-limited
//!    trajectory toward it: from rest at the measured speed on engage, reshaped from its current
//!    state on a set-speed change (so the envelope's rate limits are not what shapes the
//!    command); with `"step"` it is the set speed. The
//!    cruise frame's SET_SPEED itself is never the target: a refused set speed, or one shown
//!    with REQUEST = none, must not move the vehicle. A fresh engage request from outside
//!    Active first chooses the structure ([`super::structures`]): one with no valid design is
//!    refused here, before the envelope (no engage, STRUCTURE_REFUSED in the status frame).
//! 3. The envelope decides the state and the command to send.
//! 4. ACTUATOR_CMD is encoded every tick. Should the DBC not carry the command (the start-up
//!    checks of [`super::dbc_check`] exclude it), the safe command goes out instead and the
//!    envelope's `config_ok` input turns false for good: Fault with the CONFIG bit from the
//!    next tick, a count, and an error line at most once a second.
//! 5. The controller is told the command that went out (`commit`), or, on the tick of
//!    engagement, the chosen structure starts running from rest (bumpless: deviations are
//!    zero there).
//! 6. IMCD_STATUS at the status period. Its FAULT_BITS are every bit seen since the previous
//!    status frame, so a fault that lasts one tick (a foreign frame, a CRC burst that then goes
//!    stale) is still reported; its LOOP_LATENESS_US is likewise the worst of the ticks since the
//!    previous status frame, as the DBC defines it. A status frame that cannot be encoded is not sent (counted,
//!    logged at most once a second): telemetry never puts another frame in its place.

use std::time::Duration;

use crate::can::{Dbc, EncodeError, Frame, MessageCodec, Received};
use crate::imc::setpoint::{Profile, Shaper};
use crate::safety::{BusHealth, Command, Envelope, FaultBits, Inputs, Output, State};

use super::actuator::{ActuatorMap, RequestMap};
use super::bus_inputs::{BusInputs, FrameRole, InputSetup, InputSetupError, Snapshot};
use super::dbc_check::{self, DbcCheckError};
use super::logging::RateLimited;
use super::signals;
use super::structures::{self, Controllers, StructureRefusal, StructureSet};

/// At most one log line per this period for a repeated encode failure.
const ENCODE_LOG_PERIOD: Duration = Duration::from_secs(1);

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
    /// A fresh engage request refused for its structure (the envelope never saw it).
    pub structure_refused: Option<StructureRefusal>,
}

/// The first half of a tick ([`ControlLoop::command`]): the ACTUATOR_CMD to send now, and
/// what [`ControlLoop::complete`] needs to finish the tick.
#[derive(Clone, Copy, Debug)]
#[must_use = "send the actuator frame, then pass this to ControlLoop::complete"]
pub struct TickCommand {
    /// The ACTUATOR_CMD frame to send now.
    pub actuator: Frame,
    /// The command that goes out, as the controller sees it (plant units).
    applied: f64,
    now_ns: u64,
    health: LoopHealth,
    safety: Output,
    inputs: Snapshot,
    requested_effort: f64,
    structure_refused: Option<StructureRefusal>,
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
    /// The safe command cannot be encoded with this DBC.
    #[error("ACTUATOR_CMD cannot carry the safe command: {0}")]
    Encode(String),
    /// The DBC cannot carry what the configuration asks for (see [`dbc_check`]).
    #[error(transparent)]
    Check(#[from] DbcCheckError),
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
    /// `[setpoint]`: a set-speed change reaches the controller shaped, or as a step.
    pub setpoint: crate::imc::setpoint::SetpointConfig,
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
    controllers: Controllers,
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
    i_structure: usize,
    status_period_ns: u64,
    next_status_ns: Option<u64>,
    /// Fault bits seen since the last status frame or state change, whichever is later.
    status_faults: FaultBits,
    /// Worst wake-up lateness since the last status frame, us.
    status_lateness_us: f64,
    /// The set speed the envelope accepted, as of the last tick, m/s (None when not Active).
    set_speed_mps: Option<f64>,
    /// The reference shaper (None: `profile = "step"`, the set speed is the reference).
    shaper: Option<Shaper>,
    /// Engagement point: speed y0 (m/s) and effort u0 (plant units).
    y0: f64,
    u0: f64,
    computed: bool,
    /// The safe command pre-encoded at construction: sent only if even re-encoding the safe
    /// command fails (which the start-up checks rule out).
    safe_fallback: Frame,
    /// No ACTUATOR_CMD encode has failed since start (latched): the envelope's `config_ok`.
    encode_ok: bool,
    actuator_failures: u64,
    status_failures: u64,
    actuator_log: RateLimited,
    status_log: RateLimited,
    /// The time of the latest tick, ns, for rate-limiting logs outside a tick.
    last_now_ns: u64,
    /// The daemon is stopping: every tick is a cancel, no engage is taken.
    stopping: bool,
    /// A [`ControlLoop::command`] awaits its [`ControlLoop::complete`].
    open_tick: bool,
}

impl ControlLoop {
    /// Builds the loop from the DBC, the design and the setup, after checking that the DBC
    /// carries everything the setup can send and judges (see [`dbc_check`]). Logs a warning
    /// for each consumed message that runs without counter or CRC by
    /// `bus.unprotected_messages`.
    pub fn new(
        dbc: &Dbc,
        designs: &StructureSet,
        setup: &LoopSetup,
    ) -> Result<ControlLoop, SetupError> {
        let waivers = dbc_check::check(dbc, setup)?;
        let inputs = BusInputs::new(dbc, &setup.inputs)?;
        let controllers = Controllers::new(designs)?;
        let envelope = Envelope::new(setup.envelope)?;
        let actuator = Tx::new(dbc, &setup.actuator_message)?;
        let status = Tx::new(dbc, &setup.status_message)?;
        for w in &waivers {
            tracing::warn!(
                "{} has no {} in the DBC: its {} check is OFF (bus.unprotected_messages)",
                w.message,
                w.lacks,
                w.lacks
            );
        }
        let (i_throttle, i_brake, i_active) = (
            actuator.index(signals::THROTTLE_PCT)?,
            actuator.index(signals::BRAKE_PCT)?,
            actuator.index(signals::ACTIVE)?,
        );
        let safe = envelope.safe_command();
        let mut safe_values = actuator.values.clone();
        safe_values[i_throttle] = safe.throttle_pct;
        safe_values[i_brake] = safe.brake_pct;
        safe_values[i_active] = 0.0;
        let safe_fallback = actuator
            .codec
            .encode(&safe_values, 0)
            .map_err(|e| SetupError::Encode(e.to_string()))?;
        Ok(ControlLoop {
            safe_fallback,
            encode_ok: true,
            actuator_failures: 0,
            status_failures: 0,
            actuator_log: RateLimited::new(ENCODE_LOG_PERIOD),
            status_log: RateLimited::new(ENCODE_LOG_PERIOD),
            last_now_ns: 0,
            i_throttle,
            i_brake,
            i_active,
            i_state: status.index(signals::STATE)?,
            i_faults: status.index(signals::FAULT_BITS)?,
            i_overruns: status.index(signals::LOOP_OVERRUNS)?,
            i_error: status.index(signals::SPEED_ERROR)?,
            i_lateness: status.index(signals::LOOP_LATENESS_US)?,
            i_traction: status.index(signals::TRACTION_REDUCTION_PCT)?,
            i_structure: status.index(signals::ACTIVE_STRUCTURE)?,
            inputs,
            controllers,
            envelope,
            map: setup.actuator,
            actuator,
            status,
            status_period_ns: setup.status_period_ns,
            next_status_ns: None,
            status_faults: FaultBits::EMPTY,
            status_lateness_us: 0.0,
            set_speed_mps: None,
            shaper: (setup.setpoint.profile == Profile::Shaped)
                .then(|| Shaper::new(setup.setpoint, setup.envelope.period_s, 0.0)),
            y0: 0.0,
            u0: 0.0,
            computed: false,
            stopping: false,
            open_tick: false,
        })
    }

    /// ACTUATOR_CMD encodes that failed since start (each one sent the safe command instead
    /// and latched the CONFIG fault).
    pub fn actuator_encode_failures(&self) -> u64 {
        self.actuator_failures
    }

    /// IMCD_STATUS encodes that failed since start (each one sent no status frame).
    pub fn status_encode_failures(&self) -> u64 {
        self.status_failures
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
        match self.encode_actuator(safe, self.last_now_ns) {
            Ok(f) | Err(f) => f,
        }
    }

    fn set_actuator(&mut self, c: Command) {
        self.actuator.values[self.i_throttle] = c.throttle_pct;
        self.actuator.values[self.i_brake] = c.brake_pct;
        self.actuator.values[self.i_active] = if c.active { 1.0 } else { 0.0 };
    }

    /// Encodes `c`; on failure `Err` carries the safe command's frame instead. A failure
    /// means the DBC cannot carry what the envelope decided (the start-up checks exclude it),
    /// so it is never papered over: it latches the CONFIG fault (from the next tick the
    /// supervisor is in Fault), is counted, and logged at most once per second.
    fn encode_actuator(&mut self, c: Command, now_ns: u64) -> Result<Frame, Frame> {
        self.set_actuator(c);
        let e = match self.actuator.encode() {
            Ok(f) => return Ok(f),
            Err(e) => e,
        };
        self.encode_ok = false;
        self.actuator_failures += 1;
        if let Some(suppressed) = self.actuator_log.allow(now_ns) {
            tracing::error!(
                error = %e,
                suppressed,
                failures = self.actuator_failures,
                "ACTUATOR_CMD cannot carry the command; sent the safe command, CONFIG fault latched"
            );
        }
        let safe = self.envelope.safe_command();
        self.set_actuator(safe);
        // The safe command was checked at start-up; the pre-encoded frame is the last resort.
        Err(self.actuator.encode().unwrap_or(self.safe_fallback))
    }

    /// Runs one control period at `now_ns` (ns, any monotonic origin).
    pub fn tick(&mut self, now_ns: u64, health: LoopHealth) -> TickOutput {
        let c = self.command(now_ns, health);
        self.complete(c)
    }

    /// The first half of [`Self::tick`]: everything the ACTUATOR_CMD depends on (steps 1-4).
    /// The run-time thread sends [`TickCommand::actuator`] before [`Self::complete`] does the
    /// rest, which only prepares the next period and the telemetry, so that none of it lies
    /// between a trigger frame and its command (BENCHMARKS.md, frame-to-command latency).
    /// Every `command` must be followed by its `complete` before the next `command`.
    pub fn command(&mut self, now_ns: u64, health: LoopHealth) -> TickCommand {
        debug_assert!(!self.open_tick, "command() twice without complete()");
        self.open_tick = true;
        self.last_now_ns = now_ns;
        let snap = self.inputs.snapshot(now_ns);
        let was_active = self.envelope.state() == State::Active;
        let mut requested_effort = 0.0;
        self.computed = false;
        if was_active {
            let set = self.set_speed_mps.unwrap_or(f64::NAN);
            // Shaped: the reference moves toward the accepted set speed within the comfort
            // limits (a change reshapes from the reference's current state).
            let reference = match &mut self.shaper {
                Some(s) if set.is_finite() => s.step(set),
                _ => set,
            };
            let r = reference - self.y0;
            let y = snap.speed_mps - self.y0;
            if r.is_finite() && y.is_finite() {
                requested_effort = self.u0 + self.controllers.compute(r, y);
                self.computed = true;
            } else {
                requested_effort = f64::NAN;
            }
        }
        let mut engage_request = snap.engage_request.filter(|_| !self.stopping);
        // STRUCTURE is read only with an engage from outside Active: while Active a request
        // changes the set speed and the running controller stays.
        let structure_refused = match engage_request {
            Some(_) if !was_active => self.controllers.choose(snap.engage_structure).err(),
            _ => None,
        };
        if structure_refused.is_some() {
            engage_request = None;
        }
        let inputs = Inputs {
            engage_request,
            cancel_request: snap.cancel_request || self.stopping,
            brake_pedal: snap.brake_pedal,
            validity: snap.validity,
            bus: health.bus,
            loop_healthy: health.healthy,
            foreign_sender: snap.foreign_sender,
            config_ok: self.encode_ok,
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
        if structure_refused.is_some() {
            self.status_faults |= FaultBits::STRUCTURE_REFUSED;
        }
        // f64::max ignores a NaN lateness, so one bad reading cannot blank the figure.
        self.status_lateness_us = self.status_lateness_us.max(health.lateness_us);
        // The controller is told the command that went out: the envelope's, or the safe
        // command when that could not be encoded.
        let (actuator, applied) = match self.encode_actuator(out.command, now_ns) {
            Ok(f) => (f, self.map.effort_of(out.applied)),
            Err(f) => (
                f,
                self.map
                    .effort_of(self.envelope.safe_command().as_request()),
            ),
        };
        TickCommand {
            actuator,
            applied,
            now_ns,
            health,
            safety: out,
            inputs: snap,
            requested_effort,
            structure_refused,
        }
    }

    /// The second half of [`Self::tick`] (steps 5-6): tells the controller the command that
    /// went out and encodes IMCD_STATUS when due.
    pub fn complete(&mut self, c: TickCommand) -> TickOutput {
        self.open_tick = false;
        let (out, snap) = (c.safety, c.inputs);
        if out.engaged_now {
            self.y0 = snap.speed_mps;
            self.u0 = c.applied;
            // The reference starts at rest at the measured speed, whatever the set speed.
            if let Some(s) = &mut self.shaper {
                let start = if snap.speed_mps.is_finite() {
                    snap.speed_mps
                } else {
                    out.set_speed_mps.unwrap_or(0.0)
                };
                s.reset(start);
            }
            self.controllers.engage();
        } else if self.computed && out.state == State::Active {
            self.controllers.commit(c.applied - self.u0);
        }
        let status = if self.status_due(c.now_ns) {
            self.encode_status(&out, &snap, c.health, c.now_ns)
        } else {
            None
        };
        TickOutput {
            actuator: c.actuator,
            status,
            safety: out,
            inputs: snap,
            requested_effort: c.requested_effort,
            structure_refused: c.structure_refused,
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

    /// The status frame, or `None` when it cannot be encoded: telemetry never puts another
    /// message in its place. The fault bits it would have carried go into the next one.
    fn encode_status(
        &mut self,
        out: &Output,
        snap: &Snapshot,
        health: LoopHealth,
        now_ns: u64,
    ) -> Option<Frame> {
        let speed_error = out.set_speed_mps.map_or(0.0, |s| s - snap.speed_mps);
        let faults = std::mem::take(&mut self.status_faults);
        let v = [
            (self.i_state, f64::from(out.state.code())),
            (self.i_faults, f64::from(faults.bits())),
            (self.i_overruns, health.overruns_total as f64),
            (self.i_error, speed_error),
            (
                self.i_lateness,
                std::mem::take(&mut self.status_lateness_us),
            ),
            (self.i_traction, out.traction_reduction_pct),
            (
                self.i_structure,
                f64::from(structures::status_raw(
                    (out.state == State::Active).then(|| self.controllers.running()),
                )),
            ),
        ];
        for (i, x) in v {
            self.status.set_saturating(i, x);
        }
        match self.status.encode() {
            Ok(f) => Some(f),
            // Every value was saturated into its DBC range and the loader refuses ranges the
            // field cannot hold, so this takes a DBC the checks missed.
            Err(e) => {
                self.status_faults |= faults;
                self.status_failures += 1;
                if let Some(suppressed) = self.status_log.allow(now_ns) {
                    tracing::error!(
                        error = %e,
                        suppressed,
                        failures = self.status_failures,
                        "IMCD_STATUS could not be encoded; no status frame sent"
                    );
                }
                None
            }
        }
    }
}

#[cfg(test)]
#[path = "control_loop_tests.rs"]
mod tests;
