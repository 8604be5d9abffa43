//! What the control loop knows from the bus: the latest good values of the messages imcd
//! consumes, each stream's validity (CRC, counter, length, range, staleness via
//! [`RxMonitor`]), the driver's cruise requests as edges, and foreign senders on imcd's own
//! command ID. Pure: frames and time are passed in, nothing is allocated per frame.
//!
//! Engaging needs a good frame (CRC, length, range and counter). Cancel and the brake pedal,
//! the requests to stop controlling, are taken from any frame whose CRC and length are right,
//! even when its counter shows a frame was lost before it or is a repeat: acting on them is the
//! safe direction, and a lost frame must not lose the driver's cancel. Both are also latched
//! until the next snapshot, so a press released before the tick (CANCEL then NONE, a brake
//! tap) is still seen once.

use crate::can::{
    Dbc, DecodeError, DecodeInfo, MessageCodec, Received, RxConfig, RxEvent, RxMonitor, RxStats,
};
use crate::safety::InputValidity;

use super::signals;

/// Which measurement is the controlled speed (`bus.speed_source`); its message is also the
/// frame the frame-triggered loop steps on ([`BusInputs::is_trigger`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedSource {
    /// VEHICLE_DYNAMICS.VEHICLE_SPEED (the vehicle's reference speed).
    VehicleSpeed,
    /// The mean of the four wheel speeds of WHEEL_SPEEDS.
    WheelMean,
}

/// Message names and staleness limits, from `[bus]`.
#[derive(Clone, Debug)]
pub struct InputSetup {
    /// The WHEEL_SPEEDS message's name in the DBC.
    pub wheel_speeds: String,
    /// The VEHICLE_DYNAMICS message's name.
    pub vehicle_dynamics: String,
    /// The CRUISE_CMD message's name.
    pub cruise: String,
    /// The ACTUATOR_CMD message's name (a frame with its ID from another node is a foreign sender).
    pub actuator: String,
    /// Wheel speeds / vehicle dynamics are stale after this long without a good frame, ns.
    pub stale_after_ns: u64,
    /// The cruise message is stale after this long, ns.
    pub cruise_stale_after_ns: u64,
    /// The controlled speed.
    pub speed_source: SpeedSource,
    /// Consumed messages allowed to lack an alive counter or CRC (`bus.unprotected_messages`).
    pub unprotected_messages: Vec<String>,
}

/// Why the loop's messages could not be set up from the DBC.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum InputSetupError {
    /// A configured message is not in the DBC.
    #[error("message {0:?} is not in the DBC")]
    NoMessage(String),
    /// A message lacks a signal imcd needs.
    #[error("message {message:?} has no signal {signal:?}")]
    NoSignal {
        /// The message.
        message: String,
        /// The signal.
        signal: &'static str,
    },
    /// A message has no GenMsgCycleTime, so staleness cannot be judged.
    #[error("message {0:?} has no GenMsgCycleTime attribute in the DBC")]
    NoCycleTime(String),
}

/// One consumed message stream.
#[derive(Clone, Debug)]
struct Stream {
    codec: MessageCodec,
    monitor: RxMonitor,
    /// Latest good values, by signal index.
    values: Vec<f64>,
    /// Scratch for decoding, so a bad frame never overwrites good values.
    scratch: Vec<f64>,
    /// The last bad judgement, for telling the envelope which check failed.
    last_bad: Option<RxEvent>,
}

impl Stream {
    fn new(dbc: &Dbc, name: &str, stale_after_ns: u64) -> Result<Stream, InputSetupError> {
        let codec = dbc
            .message(name)
            .ok_or_else(|| InputSetupError::NoMessage(name.to_string()))?
            .clone();
        let mut cfg = RxConfig::for_message(&codec)
            .ok_or_else(|| InputSetupError::NoCycleTime(name.to_string()))?;
        cfg.stale_cycles = (stale_after_ns.div_ceil(cfg.cycle_time_ns.max(1))).max(1) as u32;
        let n = codec.signals().len();
        Ok(Stream {
            codec,
            monitor: RxMonitor::new(cfg),
            values: vec![f64::NAN; n],
            scratch: vec![0.0; n],
            last_bad: None,
        })
    }

    fn index(&self, signal: &'static str) -> Result<usize, InputSetupError> {
        self.codec
            .signal_index(signal)
            .ok_or_else(|| InputSetupError::NoSignal {
                message: self.codec.name().to_string(),
                signal,
            })
    }

    fn observe(&mut self, rx: &Received) -> RxEvent {
        let outcome: Result<DecodeInfo, DecodeError> =
            self.codec.decode(&rx.frame, &mut self.scratch);
        let ev = self.monitor.observe(rx.t_ns, &outcome);
        match ev {
            RxEvent::Ok => self.values.copy_from_slice(&self.scratch),
            RxEvent::Ignored => {}
            bad => self.last_bad = Some(bad),
        }
        ev
    }

    fn validity(&self) -> InputValidity {
        let mut v = InputValidity::OK;
        if self.monitor.is_valid() {
            return v;
        }
        if self.monitor.is_stale() {
            v.stale = true;
            return v;
        }
        match self.last_bad {
            Some(RxEvent::Crc) => v.bad_crc = true,
            Some(RxEvent::CounterRepeat) | Some(RxEvent::CounterJump { .. }) => {
                v.bad_counter = true
            }
            Some(RxEvent::Dlc) | Some(RxEvent::Range(_)) => v.out_of_range = true,
            // Nothing good received yet: the stream has not started, which is staleness.
            _ => v.stale = true,
        }
        v
    }
}

/// True when the frame's CRC and length were right, so the decode scratch holds what it said
/// (even if its counter or a range check made it a bad frame of the stream).
fn intact(ev: RxEvent) -> bool {
    matches!(
        ev,
        RxEvent::Ok | RxEvent::Range(_) | RxEvent::CounterRepeat | RxEvent::CounterJump { .. }
    )
}

/// Which stream a frame belonged to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameRole {
    /// WHEEL_SPEEDS.
    WheelSpeeds,
    /// VEHICLE_DYNAMICS.
    VehicleDynamics,
    /// CRUISE_CMD.
    Cruise,
    /// A frame on imcd's own command ID from another node.
    Foreign,
    /// Not a message imcd consumes.
    Other,
}

/// The inputs as the loop sees them at one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Snapshot {
    /// The controlled speed, m/s (NaN before the first good frame).
    pub speed_mps: f64,
    /// Driven-wheel slip ratio.
    pub slip_ratio: f64,
    /// Longitudinal acceleration, m/s^2.
    pub long_accel_mps2: f64,
    /// The brake pedal is pressed (in the latest good frame), or was pressed in any CRC-good
    /// frame since the last tick.
    pub brake_pedal: bool,
    /// Combined validity of the streams imcd depends on.
    pub validity: InputValidity,
    /// A fresh engage (or set-speed) request with its set speed, m/s, since the last tick.
    pub engage_request: Option<f64>,
    /// The CRUISE_CMD.STRUCTURE of the frame that made that request (None without a request,
    /// or when the DBC's cruise message has no STRUCTURE signal).
    pub engage_structure: Option<f64>,
    /// The driver asks to cancel: the latest good cruise frame says CANCEL (while the stream
    /// is valid), or a CRC-good cruise frame said so since the last tick.
    pub cancel_request: bool,
    /// The set speed of the latest good cruise frame, m/s.
    pub set_speed_mps: f64,
    /// A frame on imcd's own command ID was received from another node since the last tick.
    pub foreign_sender: bool,
}

/// The consumed streams and the request edge detector.
#[derive(Clone, Debug)]
pub struct BusInputs {
    wheels: Stream,
    dynamics: Stream,
    cruise: Stream,
    actuator_id: (u32, bool),
    speed_source: SpeedSource,
    i_wheels: [usize; 4],
    i_speed: usize,
    i_slip: usize,
    i_accel: usize,
    i_brake: usize,
    i_request: usize,
    i_set: usize,
    /// CRUISE_CMD.STRUCTURE, optional: without it every engage uses `control.structure`.
    i_structure: Option<usize>,
    /// REQUEST of the previous good cruise frame; NaN before the first one.
    prev_request: f64,
    prev_set: f64,
    pending_engage: Option<f64>,
    /// STRUCTURE of the frame that set `pending_engage`.
    pending_structure: Option<f64>,
    /// A CRC-good cruise frame said CANCEL since the last snapshot.
    pending_cancel: bool,
    /// A CRC-good dynamics frame said the brake is pressed since the last snapshot.
    pending_brake: bool,
    foreign: bool,
    foreign_frames: u64,
    /// The last frame taken passed every receive check (CRC, counter, length, range).
    last_ok: bool,
}

impl BusInputs {
    /// Compiles the consumed messages from the DBC.
    pub fn new(dbc: &Dbc, setup: &InputSetup) -> Result<BusInputs, InputSetupError> {
        let wheels = Stream::new(dbc, &setup.wheel_speeds, setup.stale_after_ns)?;
        let dynamics = Stream::new(dbc, &setup.vehicle_dynamics, setup.stale_after_ns)?;
        let cruise = Stream::new(dbc, &setup.cruise, setup.cruise_stale_after_ns)?;
        let act = dbc
            .message(&setup.actuator)
            .ok_or_else(|| InputSetupError::NoMessage(setup.actuator.clone()))?;
        let mut i_wheels = [0; 4];
        for (k, name) in signals::WHEEL_SPEED.iter().enumerate() {
            i_wheels[k] = wheels.index(name)?;
        }
        Ok(BusInputs {
            i_wheels,
            i_speed: dynamics.index(signals::VEHICLE_SPEED)?,
            i_slip: dynamics.index(signals::SLIP_RATIO)?,
            i_accel: dynamics.index(signals::LONG_ACCEL)?,
            i_brake: dynamics.index(signals::BRAKE_PRESSED)?,
            i_request: cruise.index(signals::REQUEST)?,
            i_set: cruise.index(signals::SET_SPEED)?,
            i_structure: cruise.index(signals::STRUCTURE).ok(),
            actuator_id: (act.id(), act.is_extended()),
            speed_source: setup.speed_source,
            wheels,
            dynamics,
            cruise,
            // Unknown, not NONE: a REQUEST = 1 already held when imcd starts (a restart while
            // cruising) was pressed before imcd could see it, so it is no edge.
            prev_request: f64::NAN,
            prev_set: f64::NAN,
            pending_engage: None,
            pending_structure: None,
            pending_cancel: false,
            pending_brake: false,
            last_ok: false,
            foreign: false,
            foreign_frames: 0,
        })
    }

    /// The CAN identifiers imcd must receive (for kernel filters): the consumed messages and
    /// its own command ID (to detect foreign senders).
    pub fn receive_ids(&self) -> [(u32, bool); 4] {
        let id = |c: &MessageCodec| (c.id(), c.is_extended());
        [
            id(&self.wheels.codec),
            id(&self.dynamics.codec),
            id(&self.cruise.codec),
            self.actuator_id,
        ]
    }

    /// [`BusInputs::receive_ids`] as the receive filter a bus node or socket takes.
    pub fn receive_filter(&self) -> crate::can::bus::RxFilter {
        crate::can::bus::RxFilter::Ids(
            self.receive_ids()
                .iter()
                .map(|&(id, extended)| crate::can::bus::FrameId { id, extended })
                .collect(),
        )
    }

    /// Takes one received frame into account.
    pub fn on_frame(&mut self, rx: &Received) -> FrameRole {
        let key = (rx.frame.id(), rx.frame.is_extended());
        let matches = |c: &MessageCodec| (c.id(), c.is_extended()) == key;
        self.last_ok = false;
        if key == self.actuator_id {
            self.foreign = true;
            self.foreign_frames += 1;
            FrameRole::Foreign
        } else if matches(&self.wheels.codec) {
            self.last_ok = self.wheels.observe(rx) == RxEvent::Ok;
            FrameRole::WheelSpeeds
        } else if matches(&self.dynamics.codec) {
            let ev = self.dynamics.observe(rx);
            self.last_ok = ev == RxEvent::Ok;
            if intact(ev) && self.dynamics.scratch[self.i_brake] >= 0.5 {
                self.pending_brake = true;
            }
            FrameRole::VehicleDynamics
        } else if matches(&self.cruise.codec) {
            let ev = self.cruise.observe(rx);
            self.last_ok = ev == RxEvent::Ok;
            let cancel =
                intact(ev) && self.cruise.scratch[self.i_request] == signals::request::CANCEL;
            if cancel {
                self.pending_cancel = true;
            }
            if ev == RxEvent::Ok {
                self.on_cruise();
            } else if cancel {
                // The request was seen at CANCEL, so an ENGAGE after it is a new press.
                self.prev_request = signals::request::CANCEL;
            }
            FrameRole::Cruise
        } else {
            FrameRole::Other
        }
    }

    /// Edge detection on the driver's requests: an engage is REQUEST turning to engage, or a
    /// new SET_SPEED with REQUEST engage (a set-speed change while engaged). The first good
    /// cruise frame only sets the reference: what it holds was not seen turning.
    fn on_cruise(&mut self) {
        let req = self.cruise.values[self.i_request];
        let set = self.cruise.values[self.i_set];
        let is_engage = req == signals::request::ENGAGE;
        let seen_before = !self.prev_request.is_nan();
        let edge = seen_before
            && is_engage
            && (self.prev_request != signals::request::ENGAGE || set != self.prev_set);
        if edge {
            self.pending_engage = Some(set);
            self.pending_structure = self.i_structure.map(|i| self.cruise.values[i]);
        }
        self.prev_request = req;
        self.prev_set = set;
    }

    /// Advances time (staleness) and returns the inputs for this tick; consumes the request
    /// edge and the foreign-sender flag.
    pub fn snapshot(&mut self, now_ns: u64) -> Snapshot {
        self.wheels.monitor.tick(now_ns);
        self.dynamics.monitor.tick(now_ns);
        self.cruise.monitor.tick(now_ns);
        let mut validity = InputValidity::OK;
        for s in [&self.wheels, &self.dynamics, &self.cruise] {
            let v = s.validity();
            validity.stale |= v.stale;
            validity.bad_crc |= v.bad_crc;
            validity.bad_counter |= v.bad_counter;
            validity.out_of_range |= v.out_of_range;
        }
        let d = &self.dynamics.values;
        let speed = match self.speed_source {
            SpeedSource::VehicleSpeed => d[self.i_speed],
            SpeedSource::WheelMean => {
                self.i_wheels
                    .iter()
                    .map(|&i| self.wheels.values[i])
                    .sum::<f64>()
                    / 4.0
            }
        };
        let cruise_valid = self.cruise.monitor.is_valid();
        let cancel_edge = std::mem::take(&mut self.pending_cancel);
        let brake_edge = std::mem::take(&mut self.pending_brake);
        Snapshot {
            speed_mps: speed,
            slip_ratio: d[self.i_slip],
            long_accel_mps2: d[self.i_accel],
            brake_pedal: brake_edge || d[self.i_brake] >= 0.5,
            validity,
            engage_request: self.pending_engage.take(),
            engage_structure: self.pending_structure.take(),
            cancel_request: cancel_edge
                || (cruise_valid && self.cruise.values[self.i_request] == signals::request::CANCEL),
            set_speed_mps: self.cruise.values[self.i_set],
            foreign_sender: std::mem::take(&mut self.foreign),
        }
    }

    /// Receive statistics of (wheel speeds, vehicle dynamics, cruise), and foreign frames seen.
    pub fn stats(&self) -> (RxStats, RxStats, RxStats, u64) {
        (
            *self.wheels.monitor.stats(),
            *self.dynamics.monitor.stats(),
            *self.cruise.monitor.stats(),
            self.foreign_frames,
        )
    }

    /// True when the DBC's cruise message carries STRUCTURE (else every engage uses the
    /// configured structure).
    pub fn has_structure(&self) -> bool {
        self.i_structure.is_some()
    }

    /// True when the frame just taken ([`BusInputs::on_frame`] returned `role`) steps the
    /// frame-triggered loop: the speed source's, and intact. A frame that fails a receive check
    /// (bad CRC, repeated or skipped counter, wrong length, out of range) carries no new
    /// measurement; ticking on it would let a faulty or foreign node set the loop's rate,
    /// which the controller was discretised for. The deadline tick covers its period.
    pub fn steps_loop(&self, role: FrameRole) -> bool {
        self.last_ok && self.is_trigger(role)
    }

    /// True when the frame is the one the frame-triggered loop steps on (the speed source's).
    pub fn is_trigger(&self, role: FrameRole) -> bool {
        matches!(
            (self.speed_source, role),
            (SpeedSource::VehicleSpeed, FrameRole::VehicleDynamics)
                | (SpeedSource::WheelMean, FrameRole::WheelSpeeds)
        )
    }
}
