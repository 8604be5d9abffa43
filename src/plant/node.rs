//! The emulator node without I/O: frames in with their receive times, frames out with their
//! send times, time passed in by the caller.
//!
//! Drive it by asking for [`PlantNode::next_deadline_ns`], feeding received frames with
//! [`PlantNode::on_frame`], and calling [`PlantNode::poll`] at (or after) the deadline. Every
//! event due by then happens in time order: the plant is integrated to the event's time, then
//! sensor frames (every output period from t = 0), CRUISE_CMD (every cruise period from t = 0,
//! plus an event frame at each press), foreign-sender frames, and frames whose fault delay
//! has expired go to the output. The run ends at the scenario duration (events at exactly
//! that time do not happen). [`super::runner`] drives a node over a bus with a real or
//! simulated clock; tests may also drive it by hand.

use tracing::warn;

use super::actuator::{Actuator, ActuatorStats};
use super::driver::Driver;
use super::error::PlantError;
use super::faults::{FaultStats, Faults, Foreign, Slot};
use super::model::{PlantModel, PlantOutputs};
use super::names;
use super::prng::Pcg32;
use super::realistic::Road;
use super::scenario::Scenario;
use super::schedule::Schedule;
use super::tx::OutMessage;
use crate::can::{Dbc, Frame, RxEvent};

const WHEEL: Slot = 0;
const DYNAMICS: Slot = 1;
const CRUISE: Slot = 2;

/// A frame the node sends, with the time it is due on the bus (ns from the run's start).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emitted {
    /// Send time, ns.
    pub t_ns: u64,
    /// The frame.
    pub frame: Frame,
}

/// The plant's state at one sensor output time (for logs and tests).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Time, ns.
    pub t_ns: u64,
    /// Effort commanded by the last used ACTUATOR_CMD (0 when inactive or released).
    pub u_cmd: f64,
    /// True while the actuator is released (no valid command within the timeout).
    pub released: bool,
    /// Effort applied over the last internal step: `u_cmd` + input disturbance - driver brake.
    pub u_applied: f64,
    /// True outputs.
    pub plant: PlantOutputs,
    /// VEHICLE_SPEED as sent (with output disturbance and noise, before quantisation), m/s.
    pub speed_meas_mps: f64,
    /// Input disturbance, plant units.
    pub d_input: f64,
    /// Output disturbance, m/s.
    pub d_output_mps: f64,
    /// Road grade, percent.
    pub grade_pct: f64,
    /// Peak friction coefficient of the road surface.
    pub mu_max: f64,
    /// Brake pedal pressed.
    pub brake_pressed: bool,
    /// The driver interface's set speed, m/s.
    pub set_speed_mps: f64,
}

/// What one [`PlantNode::poll`] produced; reuse it across polls (clear it in between).
#[derive(Clone, Debug, Default)]
pub struct NodeOutput {
    /// Frames to send, in time order.
    pub frames: Vec<Emitted>,
    /// One sample per sensor output time.
    pub samples: Vec<Sample>,
}

impl NodeOutput {
    /// Empties both lists, keeping their memory.
    pub fn clear(&mut self) {
        self.frames.clear();
        self.samples.clear();
    }
}

/// Frames handed out for sending, per message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SentCounts {
    /// WHEEL_SPEEDS.
    pub wheel_speeds: u64,
    /// VEHICLE_DYNAMICS.
    pub vehicle_dynamics: u64,
    /// CRUISE_CMD.
    pub cruise_cmd: u64,
    /// Foreign ACTUATOR_CMD.
    pub foreign: u64,
}

/// Counts of a node's run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// Received ACTUATOR_CMD.
    pub actuator: ActuatorStats,
    /// Fault effects.
    pub faults: FaultStats,
    /// Frames out.
    pub sent: SentCounts,
    /// Frames the codec refused to encode (a bug or a non-finite plant state; logged).
    pub encode_errors: u64,
}

/// The emulator node.
#[derive(Clone, Debug)]
pub struct PlantNode {
    model: PlantModel,
    schedule: Schedule,
    driver: Driver,
    faults: Faults,
    actuator: Actuator,
    msgs: [OutMessage; 3],
    i_wheel: [usize; 4],
    i_dyn: [usize; 4],
    i_cruise: [usize; 3],
    foreign_msg: OutMessage,
    i_foreign: [usize; 3],
    noise: Pcg32,
    noise_std_mps: f64,
    dt_ns: u64,
    out_period_ns: u64,
    cruise_period_ns: u64,
    duration_ns: u64,
    plant_t_ns: u64,
    next_output_ns: u64,
    next_cruise_ns: u64,
    finished: bool,
    u_cmd: f64,
    u_applied: f64,
    sent: SentCounts,
    encode_errors: u64,
    released: Vec<(u64, Frame)>,
    foreign_due: Vec<Foreign>,
}

/// A raw-value fault must name a signal of its message, with a raw value its field holds.
fn check_raw_value(f: &super::scenario::Fault, msgs: &[OutMessage; 3]) -> Result<(), PlantError> {
    let super::scenario::Fault::RawValue {
        message,
        signal,
        raw,
        ..
    } = f
    else {
        return Ok(());
    };
    let Some(m) = msgs.iter().find(|m| m.codec().name() == message) else {
        return Ok(()); // the scenario check already refused the message name
    };
    let bad = |reason: String| PlantError::Parameter {
        name: "fault.signal",
        reason,
    };
    let i = m.codec().signal_index(signal).ok_or_else(|| {
        bad(format!(
            "raw-value fault: {message} has no signal {signal:?}"
        ))
    })?;
    let s = &m.codec().signals()[i];
    if s.role() != crate::can::SignalRole::Data {
        return Err(bad(format!(
            "raw-value fault: {signal} is the counter or CRC (use jump-counter, freeze-counter or corrupt-crc)"
        )));
    }
    let bits = u32::from(s.size()).min(63);
    let (lo, hi) = match s.kind() {
        crate::can::ValueKind::Signed => (-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1),
        _ => (0, (1i64 << bits) - 1),
    };
    if !(lo..=hi).contains(raw) {
        return Err(bad(format!(
            "raw-value fault: raw {raw} does not fit {signal}'s {}-bit field ({lo}..={hi})",
            s.size()
        )));
    }
    Ok(())
}

fn idx<const N: usize>(v: Vec<usize>) -> [usize; N] {
    let mut a = [0; N];
    a.copy_from_slice(&v);
    a
}

impl PlantNode {
    /// A node for scenario `s` (already checked by [`Scenario::parse`]) on the bus `dbc`.
    pub fn new(s: &Scenario, dbc: &Dbc) -> Result<Self, PlantError> {
        s.check()?;
        let model = PlantModel::from_scenario(s)?;
        let base = s.plant.realistic.clone().unwrap_or_default().tyre();
        let (wheel, iw) = OutMessage::new(dbc, names::WHEEL_SPEEDS, &names::WHEEL_SPEED)?;
        let (dynamics, id) = OutMessage::new(
            dbc,
            names::VEHICLE_DYNAMICS,
            &[
                names::BRAKE_PRESSED,
                names::VEHICLE_SPEED,
                names::SLIP_RATIO,
                names::LONG_ACCEL,
            ],
        )?;
        let (cruise, ic) = OutMessage::new(
            dbc,
            names::CRUISE_CMD,
            &[names::REQUEST, names::STRUCTURE, names::SET_SPEED],
        )?;
        let (foreign_msg, ifo) = OutMessage::new(
            dbc,
            names::ACTUATOR_CMD,
            &[names::THROTTLE_PCT, names::BRAKE_PCT, names::ACTIVE],
        )?;
        let msgs = [wheel, dynamics, cruise];
        for f in &s.faults {
            if let super::scenario::Fault::WrongDlc { dlc: Some(d), .. } = f {
                for (slot, m) in msgs.iter().enumerate() {
                    let targeted = f
                        .message()
                        .is_some_and(|t| t == "all" || t == super::scenario::TARGET_MESSAGES[slot]);
                    if targeted && usize::from(*d) == m.codec().dlc() {
                        return Err(PlantError::Parameter {
                            name: "fault.dlc",
                            reason: format!(
                                "wrong-dlc fault with dlc {d}, which is {}'s own length",
                                m.codec().name()
                            ),
                        });
                    }
                }
            }
        }
        for f in &s.faults {
            check_raw_value(f, &msgs)?;
        }
        Ok(PlantNode {
            model,
            schedule: Schedule::new(s, base),
            driver: Driver::new(s),
            faults: Faults::new(&s.faults, s.noise.seed),
            actuator: Actuator::new(dbc, s)?,
            msgs,
            i_wheel: idx(iw),
            i_dyn: idx(id),
            i_cruise: idx(ic),
            foreign_msg,
            i_foreign: idx(ifo),
            noise: Pcg32::new(s.noise.seed, 0x006e_6f69_7365), // stream "noise"
            noise_std_mps: s.noise.speed_std_mps,
            dt_ns: s.internal_step_ns(),
            out_period_ns: s.output_period_ns(),
            cruise_period_ns: s.cruise_period_ns(),
            duration_ns: s.duration_ns(),
            plant_t_ns: 0,
            next_output_ns: 0,
            next_cruise_ns: 0,
            finished: false,
            u_cmd: 0.0,
            u_applied: 0.0,
            sent: SentCounts::default(),
            encode_errors: 0,
            released: Vec::new(),
            foreign_due: Vec::new(),
        })
    }

    /// The identifier the node consumes (ACTUATOR_CMD), for the receive filter.
    pub fn actuator_id(&self) -> (u32, bool) {
        self.actuator.id()
    }

    /// A frame received at `t_ns`. Only ACTUATOR_CMD is used (`None` for anything else); a
    /// frame stamped before the plant's current time takes effect at the next internal step.
    pub fn on_frame(&mut self, t_ns: u64, frame: &Frame) -> Option<RxEvent> {
        self.actuator.on_frame(t_ns, frame)
    }

    /// When the node next has something to do, ns (the scenario duration at the latest).
    pub fn next_deadline_ns(&self) -> u64 {
        [
            Some(self.next_output_ns),
            Some(self.next_cruise_ns),
            self.driver.next_press_ns(),
            self.faults.next_foreign_ns(),
            self.faults.next_due_ns(),
        ]
        .into_iter()
        .flatten()
        .fold(self.duration_ns, u64::min)
    }

    /// Runs every event due by `now_ns`, appending frames and samples to `out`.
    pub fn poll(&mut self, now_ns: u64, out: &mut NodeOutput) {
        while !self.finished {
            let t = self.next_deadline_ns();
            if t > now_ns {
                break;
            }
            if t >= self.duration_ns {
                self.integrate_to(self.duration_ns);
                self.finished = true;
                self.faults.discard_queue();
                break;
            }
            self.integrate_to(t);
            self.process_at(t, out);
        }
    }

    /// Polls deadline after deadline to the end of the run with no frames received (the
    /// offline mode), collecting everything in `out`.
    pub fn run_to_end(&mut self, out: &mut NodeOutput) {
        while !self.finished {
            let t = self.next_deadline_ns();
            self.poll(t, out);
        }
    }

    /// True once the scenario's duration is reached.
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// Time the plant has been integrated to, ns.
    pub fn plant_time_ns(&self) -> u64 {
        self.plant_t_ns
    }

    /// The run's length, ns.
    pub fn duration_ns(&self) -> u64 {
        self.duration_ns
    }

    /// The plant's true outputs now.
    pub fn outputs(&self) -> PlantOutputs {
        self.model.outputs()
    }

    /// The plant model (for inspection).
    pub fn model(&self) -> &PlantModel {
        &self.model
    }

    /// Counts so far.
    pub fn stats(&self) -> NodeStats {
        NodeStats {
            actuator: self.actuator.stats(),
            faults: self.faults.stats(),
            sent: self.sent,
            encode_errors: self.encode_errors,
        }
    }

    fn integrate_to(&mut self, t_ns: u64) {
        while self.plant_t_ns + self.dt_ns <= t_ns {
            let tau = self.plant_t_ns;
            self.u_cmd = self.actuator.effort_at(tau);
            let u = self.u_cmd + self.schedule.input(tau) - self.driver.brake_effort(tau);
            self.u_applied = u;
            let road = Road {
                grade_rad: self.schedule.grade_rad(tau),
                tyre: self.schedule.tyre(tau),
            };
            self.model.step(u, &road);
            self.plant_t_ns += self.dt_ns;
        }
    }

    fn process_at(&mut self, t: u64, out: &mut NodeOutput) {
        self.faults.log_transitions(t);
        let fired = self.driver.fire(t, self.model.outputs().speed_mps);
        if t >= self.next_output_ns {
            self.next_output_ns += self.out_period_ns;
            let sample = self.emit_sensors(t);
            out.samples.push(sample);
        }
        let periodic = t >= self.next_cruise_ns;
        if periodic {
            self.next_cruise_ns += self.cruise_period_ns;
        }
        if fired || periodic {
            let c = self.driver.cruise_values(t, fired);
            let i = self.i_cruise;
            let m = &mut self.msgs[CRUISE];
            m.set(i[0], c.request);
            m.set(i[1], c.structure);
            m.set(i[2], c.set_speed_mps);
            self.emit(CRUISE, t);
        }
        self.foreign_due.clear();
        self.faults.foreign_due(t, &mut self.foreign_due);
        for k in 0..self.foreign_due.len() {
            let f = self.foreign_due[k].clone();
            let i = self.i_foreign;
            self.foreign_msg.set(i[0], f.throttle_pct);
            self.foreign_msg.set(i[1], f.brake_pct);
            self.foreign_msg.set(i[2], if f.active { 1.0 } else { 0.0 });
            let c = self.foreign_msg.take_counter();
            match self.foreign_msg.encode(c) {
                Ok(frame) => {
                    self.sent.foreign += 1;
                    out.frames.push(Emitted { t_ns: t, frame });
                }
                Err(e) => self.encode_failed(names::ACTUATOR_CMD, &e),
            }
        }
        self.released.clear();
        self.faults.release(t, &mut self.released);
        for k in 0..self.released.len() {
            let (due, frame) = self.released[k];
            match self.slot_of(&frame) {
                Some(WHEEL) => self.sent.wheel_speeds += 1,
                Some(DYNAMICS) => self.sent.vehicle_dynamics += 1,
                Some(_) => self.sent.cruise_cmd += 1,
                None => {}
            }
            out.frames.push(Emitted { t_ns: due, frame });
        }
    }

    fn slot_of(&self, frame: &Frame) -> Option<Slot> {
        self.msgs.iter().position(|m| {
            m.codec().id() == frame.id() && m.codec().is_extended() == frame.is_extended()
        })
    }

    fn noise(&mut self) -> f64 {
        if self.noise_std_mps > 0.0 {
            self.noise_std_mps * self.noise.next_gaussian()
        } else {
            0.0
        }
    }

    fn emit_sensors(&mut self, t: u64) -> Sample {
        let o = self.model.outputs();
        let d_out = self.schedule.output_mps(t);
        let brake = self.driver.brake_pressed(t);
        for w in 0..4 {
            let v = o.wheel_speeds_mps[w] + d_out + self.noise();
            let i = self.i_wheel[w];
            self.msgs[WHEEL].set(i, v);
        }
        let speed_meas = o.speed_mps + d_out + self.noise();
        let i = self.i_dyn;
        let m = &mut self.msgs[DYNAMICS];
        m.set(i[0], if brake { 1.0 } else { 0.0 });
        m.set(i[1], speed_meas);
        m.set(i[2], o.slip_ratio);
        m.set(i[3], o.long_accel_mps2);
        self.emit(WHEEL, t);
        self.emit(DYNAMICS, t);
        Sample {
            t_ns: t,
            u_cmd: self.u_cmd,
            released: self.actuator.released(),
            u_applied: self.u_applied,
            plant: o,
            speed_meas_mps: speed_meas,
            d_input: self.schedule.input(t),
            d_output_mps: d_out,
            grade_pct: self.schedule.grade_pct(t),
            mu_max: self.schedule.tyre(t).peak().1,
            brake_pressed: brake,
            set_speed_mps: self.driver.set_speed_mps(),
        }
    }

    /// The fault pipeline for one of the node's own messages (see [`super::faults`]).
    fn emit(&mut self, slot: Slot, t: u64) {
        if self.faults.stopped(slot, t) {
            return;
        }
        let natural = self.msgs[slot].take_counter();
        let modulus = self.msgs[slot].codec().counter_modulus().unwrap_or(1);
        let counter = self.faults.counter(slot, t, natural, modulus);
        let frame = match self.msgs[slot].encode(counter) {
            Ok(f) => f,
            Err(e) => {
                let name = self.msgs[slot].codec().name().to_string();
                self.encode_failed(&name, &e);
                return;
            }
        };
        let raw = self.faults.raw_value(slot, t).and_then(|(name, raw)| {
            // Checked in new(): every raw-value fault's signal is in its message.
            self.msgs[slot].codec().signal_index(name).map(|i| (i, raw))
        });
        let frame = match raw {
            Some((i, raw)) => {
                self.faults.count_raw_value();
                self.msgs[slot].with_raw(frame, i, raw)
            }
            None => frame,
        };
        let frame = self
            .faults
            .mangle(slot, t, frame, self.msgs[slot].crc_byte());
        if self.faults.dropped(slot, t) {
            return;
        }
        self.faults.enqueue(slot, t, frame);
    }

    fn encode_failed(&mut self, message: &str, e: &crate::can::EncodeError) {
        self.encode_errors += 1;
        if self.encode_errors == 1 {
            warn!(message, error = %e, "frame not sent: encoding failed");
        }
    }
}
