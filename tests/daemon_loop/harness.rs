//! The test rig: imcd's control loop, a scripted plant node and a driver node on one in-memory
//! CAN bus with a hand-driven clock. No wall time, no sleeps: one [`Rig::step`] is one loop
//! period.
//!
//! Per step, at `t_k = T0 + k T`:
//! 1. The plant node sends WHEEL_SPEEDS and VEHICLE_DYNAMICS for its current speed; the driver
//!    node sends CRUISE_CMD every 100 ms and on every change (a button event); an intruder
//!    node sends an ACTUATOR_CMD frame when asked.
//! 2. The daemon node's receive queue is drained into [`ControlLoop::on_frame`] and the loop
//!    ticks at `t_k`; its ACTUATOR_CMD (and IMCD_STATUS when due) is sent on the bus.
//! 3. The plant node receives what the daemon sent, decodes ACTUATOR_CMD, applies
//!    u = THROTTLE_PCT / k_t - BRAKE_PCT / k_b (even when ACTIVE = 0) and advances one period.
//!
//! The plant is eq 4.9 (`imc::models::full`) discretised by exact ZOH at the loop period, in
//! deviation form around `V0_MPS`: u = 0 holds the vehicle at `V0_MPS`.

use imcd::can::bus::FrameId;
use imcd::can::mem::{ManualClock, MemBus, MemRx, MemTx, NodeConfig};
use imcd::can::{Bus, BusEvent, BusTx, Dbc, Frame, MessageCodec, Received, RxFilter};
use imcd::daemon::config::{load_from, Config, Overrides};
use imcd::daemon::control_loop::{ControlLoop, LoopHealth, TickOutput};
use imcd::daemon::setup::{prepare, Prepared};
use imcd::lti::{c2d_zoh, DiscreteSs, DiscreteSsState, Ss};
use nalgebra::DMatrix;

/// The operating speed the plant model is linearised around, m/s.
pub const V0_MPS: f64 = 20.0;
/// Time of step 0, ns (any origin will do; not zero, so no edge case hides there).
const T0_NS: u64 = 1_000_000_000;
/// The driver interface's cyclic period, ns (CRUISE_CMD is 10 Hz in the DBC).
const CRUISE_PERIOD_NS: u64 = 100_000_000;

/// A path inside the package.
pub fn path(rel: &str) -> String {
    format!("{}/{rel}", env!("CARGO_MANIFEST_DIR"))
}

/// The shipped defaults.
pub const SHIPPED: &str = "systemd/imcd.toml";
/// Wide-open limits, for comparing with the simulation.
pub const TRACKING: &str = "tests/fixtures/daemon/tracking.toml";
/// A rig that holds a brake outside Active, slower fault handling.
pub const RIG: &str = "tests/fixtures/daemon/rig.toml";

/// Everything a test needs from one configuration, built once.
#[derive(Clone)]
pub struct Built {
    /// The loaded configuration.
    pub cfg: Config,
    /// Design, report and loop setup.
    pub prepared: Prepared,
    /// The bus contract.
    pub dbc: Dbc,
    /// A fresh loop (cloned into each rig).
    pub lp: ControlLoop,
}

impl Built {
    /// Loads `rel` (a path inside the package) and builds the loop from it.
    pub fn load(rel: &str) -> Built {
        Built::load_with_env(rel, &[])
    }

    /// Like [`Built::load`], with `IMCD_*` variables as `(name, value)` pairs.
    #[allow(dead_code)] // not every test file of the harness uses it
    pub fn load_with_env(rel: &str, env: &[(&str, &str)]) -> Built {
        let dbc = Dbc::from_file(path("dbc/imcd.dbc")).expect("the shipped DBC loads");
        Built::load_with_dbc(rel, env, dbc)
    }

    /// Like [`Built::load_with_env`], with `dbc` in place of the shipped DBC.
    pub fn load_with_dbc(rel: &str, env: &[(&str, &str)], dbc: Dbc) -> Built {
        let cfg = load_from(
            std::path::Path::new(&path(rel)),
            env.iter().map(|(k, v)| (k.to_string(), v.to_string())),
            &Overrides::default(),
        )
        .unwrap_or_else(|e| panic!("{rel}: {e}"));
        let prepared = prepare(&cfg).unwrap_or_else(|e| panic!("{rel}: {e}"));
        let lp =
            ControlLoop::new(&dbc, &prepared.structures, &prepared.setup).expect("loop builds");
        Built {
            cfg,
            prepared,
            dbc,
            lp,
        }
    }

    /// Loop period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.cfg.run_loop.rate_hz
    }
}

/// The driver's cruise interface as the script sets it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Driver {
    /// CRUISE_CMD.REQUEST: 0 none, 1 engage, 2 cancel.
    pub request: f64,
    /// CRUISE_CMD.SET_SPEED, m/s.
    pub set_speed_mps: f64,
    /// CRUISE_CMD.STRUCTURE: 0 1-DOF, 1 2-DOF (the rig starts at 1).
    pub structure: f64,
}

/// How the scripted sensors misbehave. A frame not sent still advances its alive counter
/// (it was lost on the wire), except with `freeze_dynamics_counter`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensors {
    /// VEHICLE_DYNAMICS.BRAKE_PRESSED.
    pub brake_pressed: bool,
    /// VEHICLE_DYNAMICS.SLIP_RATIO.
    pub slip_ratio: f64,
    /// Added to the true speed in both speed messages (a sensor disturbance), m/s.
    pub speed_offset_mps: f64,
    /// Send WHEEL_SPEEDS this step.
    pub send_wheels: bool,
    /// Send VEHICLE_DYNAMICS this step.
    pub send_dynamics: bool,
    /// Send CRUISE_CMD when due.
    pub send_cruise: bool,
    /// Flip bit 0 of byte 3 of VEHICLE_DYNAMICS after encoding (VEHICLE_SPEED's high byte:
    /// +-2.56 m/s if it were believed), so the CRC no longer matches.
    pub corrupt_dynamics: bool,
    /// Send VEHICLE_DYNAMICS with its alive counter stuck at the last value sent.
    pub freeze_dynamics_counter: bool,
}

impl Default for Sensors {
    fn default() -> Self {
        Sensors {
            brake_pressed: false,
            slip_ratio: 0.0,
            speed_offset_mps: 0.0,
            send_wheels: true,
            send_dynamics: true,
            send_cruise: true,
            corrupt_dynamics: false,
            freeze_dynamics_counter: false,
        }
    }
}

/// ACTUATOR_CMD as decoded from the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Actuator {
    /// THROTTLE_PCT, %.
    pub throttle_pct: f64,
    /// BRAKE_PCT, %.
    pub brake_pct: f64,
    /// ACTIVE.
    pub active: bool,
}

/// IMCD_STATUS as decoded from the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Status {
    /// STATE code: 0 off, 1 standby, 2 active, 3 fault.
    pub state: u8,
    /// FAULT_BITS.
    pub fault_bits: u16,
    /// COUNTER.
    pub counter: u8,
    /// SPEED_ERROR, m/s.
    pub speed_error_mps: f64,
    /// ACTIVE_STRUCTURE: 0 none, 1 1-DOF, 2 2-DOF.
    pub active_structure: u8,
}

/// One step as seen on the bus.
#[derive(Clone, Copy, Debug)]
pub struct Tick {
    /// Step index.
    pub k: u64,
    /// The ACTUATOR_CMD the daemon sent this step, decoded by the plant.
    pub cmd: Actuator,
    /// The IMCD_STATUS it sent this step, if any.
    pub status: Option<Status>,
    /// The loop's own account of the step (state, fault bits, inputs).
    pub out: TickOutput,
    /// The plant's true speed this step (before this step's command acts), m/s.
    pub speed_mps: f64,
}

struct Codec {
    codec: MessageCodec,
    values: Vec<f64>,
    counter: u8,
}

impl Codec {
    fn new(dbc: &Dbc, name: &str) -> Codec {
        let codec = dbc.message(name).expect("message in the DBC").clone();
        let values = vec![0.0; codec.signals().len()];
        Codec {
            codec,
            values,
            counter: 0,
        }
    }

    fn set(&mut self, signal: &str, v: f64) {
        let i = self.codec.signal_index(signal).expect("signal");
        let (lo, hi) = self.codec.signals()[i].range().expect("DBC range");
        // The plant saturates before encoding, as the DBC asks of every sender.
        self.values[i] = v.clamp(lo, hi);
    }

    /// Encodes with the next counter value, or with `frozen` the one of the previous frame.
    fn encode(&mut self, frozen: bool) -> Frame {
        if !frozen {
            self.counter = self.codec.next_counter(self.counter);
        }
        self.codec
            .encode(&self.values, self.counter)
            .expect("saturated values encode")
    }

    fn id(&self) -> FrameId {
        FrameId {
            id: self.codec.id(),
            extended: self.codec.is_extended(),
        }
    }

    fn decode(&self, frame: &Frame) -> Vec<f64> {
        let mut out = vec![0.0; self.codec.signals().len()];
        self.codec
            .decode(frame, &mut out)
            .unwrap_or_else(|e| panic!("{} from the daemon: {e}", self.codec.name()));
        out
    }

    fn get(&self, values: &[f64], signal: &str) -> f64 {
        values[self.codec.signal_index(signal).expect("signal")]
    }
}

struct Node {
    tx: MemTx,
    rx: MemRx,
}

impl Node {
    fn new(bus: &MemBus, filter: RxFilter) -> Node {
        let (tx, rx) = bus
            .node(NodeConfig {
                filter,
                ..NodeConfig::default()
            })
            .split();
        Node { tx, rx }
    }

    fn send(&self, f: &Frame) {
        let outcome = self.tx.try_send(f).expect("in-memory send");
        assert_eq!(outcome, imcd::can::SendOutcome::Sent);
    }

    fn drain(&mut self) -> Vec<Received> {
        let mut v = Vec::new();
        while let Some(ev) = self.rx.try_recv() {
            match ev {
                BusEvent::Frame(r) => v.push(r),
                other => panic!("unexpected bus event {other:?}"),
            }
        }
        v
    }
}

/// The loop, the plant and the driver on one in-memory bus.
pub struct Rig {
    /// The configuration the loop was built from.
    pub cfg: Config,
    /// The control loop under test.
    pub lp: ControlLoop,
    /// The driver's inputs; change them between steps.
    pub driver: Driver,
    /// The sensors' behaviour; change it between steps.
    pub sensors: Sensors,
    /// Loop health passed to each tick.
    pub health: LoopHealth,
    /// Steps taken.
    pub k: u64,
    /// The step in which the driver node last sent CRUISE_CMD.
    pub last_cruise_k: Option<u64>,
    clock: ManualClock,
    _bus: MemBus,
    daemon: Node,
    plant: Node,
    driver_node: Node,
    intruder: Node,
    wheels: Codec,
    dynamics: Codec,
    cruise: Codec,
    actuator: Codec,
    status: Codec,
    model: DiscreteSs,
    state: DiscreteSsState,
    sent_driver: Option<Driver>,
    next_cruise_ns: u64,
    prev_speed_mps: f64,
    foreign_pending: bool,
    throttle_per_unit: f64,
    brake_per_unit: f64,
}

impl Rig {
    /// A rig at rest at `V0_MPS`, the driver asking nothing, set speed `V0_MPS`.
    pub fn new(b: &Built) -> Rig {
        let clock = ManualClock::new(T0_NS);
        let bus = MemBus::with_clock(clock.clone());
        let lp = b.lp.clone();
        let daemon = Node::new(&bus, lp.inputs().receive_filter());
        let actuator = Codec::new(&b.dbc, &b.cfg.bus.messages.actuator);
        let status = Codec::new(&b.dbc, &b.cfg.bus.messages.status);
        let plant = Node::new(&bus, RxFilter::Ids(vec![actuator.id(), status.id()]));
        let driver_node = Node::new(&bus, RxFilter::Ids(vec![]));
        let intruder = Node::new(&bus, RxFilter::Ids(vec![]));
        let ts = b.period_s();
        let model = c2d_zoh(
            &Ss::from_tf(&imcd::imc::models::full()).expect("eq 4.9 realises"),
            ts,
        )
        .expect("ZOH");
        let state = model.state().expect("SISO");
        assert_eq!(state.feedthrough(), 0.0, "eq 4.9 is strictly proper");
        let m = &b.cfg.bus.messages;
        Rig {
            cfg: b.cfg.clone(),
            lp,
            driver: Driver {
                request: 0.0,
                set_speed_mps: V0_MPS,
                structure: 1.0,
            },
            sensors: Sensors::default(),
            health: LoopHealth::OK,
            k: 0,
            last_cruise_k: None,
            clock,
            _bus: bus,
            daemon,
            plant,
            driver_node,
            intruder,
            wheels: Codec::new(&b.dbc, &m.wheel_speeds),
            dynamics: Codec::new(&b.dbc, &m.vehicle_dynamics),
            cruise: Codec::new(&b.dbc, &m.cruise),
            actuator,
            status,
            model,
            state,
            sent_driver: None,
            next_cruise_ns: T0_NS,
            prev_speed_mps: V0_MPS,
            foreign_pending: false,
            throttle_per_unit: b.cfg.actuator.throttle_pct_per_unit,
            brake_per_unit: b.cfg.actuator.brake_pct_per_unit,
        }
    }

    /// The loop period, ns.
    pub fn period_ns(&self) -> u64 {
        self.cfg.run_loop.period_ns()
    }

    /// The plant's true speed now, m/s.
    pub fn speed_mps(&self) -> f64 {
        V0_MPS + self.state.free_output()
    }

    /// Puts the plant at the steady state of a constant effort `u` (plant units):
    /// x = (I - A)^-1 B u, so the speed holds at V0 + G(1) u.
    pub fn settle_plant_at(&mut self, u: f64) {
        let n = self.model.order();
        let i_minus_a = DMatrix::<f64>::identity(n, n) - &self.model.a;
        let x = i_minus_a
            .lu()
            .solve(&(&self.model.b * u))
            .expect("eq 4.9 has no pole at s = 0");
        self.state
            .set_x(x.as_slice())
            .expect("state length is the model order");
        self.prev_speed_mps = self.speed_mps();
    }

    /// Makes the intruder node send one ACTUATOR_CMD-ID frame before the next tick.
    pub fn send_foreign_actuator_frame(&mut self) {
        self.foreign_pending = true;
    }

    /// The steps the driver takes to press "engage" at `set_speed_mps`: REQUEST 0 for one
    /// step (so the press is an edge even if REQUEST was already 1), then 1.
    pub fn press_engage(&mut self, set_speed_mps: f64) -> Vec<Tick> {
        let mut ticks = Vec::new();
        if self.driver.request == 1.0 {
            self.driver.request = 0.0;
            ticks.push(self.step());
        }
        self.driver = Driver {
            request: 1.0,
            set_speed_mps,
            structure: self.driver.structure,
        };
        ticks.push(self.step());
        ticks
    }

    /// Runs `n` steps.
    pub fn run(&mut self, n: usize) -> Vec<Tick> {
        (0..n).map(|_| self.step()).collect()
    }

    /// One loop period (see the module doc).
    pub fn step(&mut self) -> Tick {
        let now = T0_NS + self.k * self.period_ns();
        self.clock.set_ns(now);
        let speed = self.speed_mps();
        self.send_sensors(speed);
        self.send_driver(now);
        if std::mem::take(&mut self.foreign_pending) {
            let f = self.actuator.encode(false);
            self.intruder.send(&f);
        }
        // Nothing but the daemon's frames may be queued for the plant before the daemon runs.
        for r in self.plant.drain() {
            assert_ne!(
                r.frame.id(),
                self.status.codec.id(),
                "a status frame on the bus not sent by the daemon in this step"
            );
        }

        for r in self.daemon.drain() {
            self.lp.on_frame(&r);
        }
        let out = self.lp.tick(now, self.health);
        self.daemon.send(&out.actuator);
        if let Some(s) = &out.status {
            self.daemon.send(s);
        }

        let mut cmd = None;
        let mut status = None;
        for r in self.plant.drain() {
            assert_eq!(r.t_ns, now, "the bus timestamps with the simulated clock");
            if r.frame.id() == self.actuator.codec.id() {
                assert!(cmd.is_none(), "one ACTUATOR_CMD per period");
                let v = self.actuator.decode(&r.frame);
                let a = &self.actuator;
                cmd = Some(Actuator {
                    throttle_pct: a.get(&v, "THROTTLE_PCT"),
                    brake_pct: a.get(&v, "BRAKE_PCT"),
                    active: a.get(&v, "ACTIVE") == 1.0,
                });
            } else {
                assert!(status.is_none(), "at most one IMCD_STATUS per period");
                let v = self.status.decode(&r.frame);
                let s = &self.status;
                status = Some(Status {
                    state: s.get(&v, "STATE") as u8,
                    fault_bits: s.get(&v, "FAULT_BITS") as u16,
                    counter: s.get(&v, "COUNTER") as u8,
                    speed_error_mps: s.get(&v, "SPEED_ERROR"),
                    active_structure: s.get(&v, "ACTIVE_STRUCTURE") as u8,
                });
            }
        }
        let cmd = cmd.expect("the daemon sends ACTUATOR_CMD every period");
        assert_eq!(
            status.is_some(),
            out.status.is_some(),
            "the status frame the loop made is the one on the bus"
        );
        // The plant applies the command whatever ACTIVE says: a safe command must be safe as
        // percentages too.
        let u = cmd.throttle_pct / self.throttle_per_unit - cmd.brake_pct / self.brake_per_unit;
        self.prev_speed_mps = speed;
        self.state.commit(u);
        let tick = Tick {
            k: self.k,
            cmd,
            status,
            out,
            speed_mps: speed,
        };
        self.k += 1;
        tick
    }

    fn send_sensors(&mut self, speed: f64) {
        let s = self.sensors;
        let measured = speed + s.speed_offset_mps;
        for name in [
            "WHEEL_SPEED_FL",
            "WHEEL_SPEED_FR",
            "WHEEL_SPEED_RL",
            "WHEEL_SPEED_RR",
        ] {
            self.wheels.set(name, measured);
        }
        let f = self.wheels.encode(false);
        if s.send_wheels {
            self.plant.send(&f);
        }
        let accel = (speed - self.prev_speed_mps) * self.cfg.run_loop.rate_hz;
        self.dynamics
            .set("BRAKE_PRESSED", if s.brake_pressed { 1.0 } else { 0.0 });
        self.dynamics.set("VEHICLE_SPEED", measured);
        self.dynamics.set("SLIP_RATIO", s.slip_ratio);
        self.dynamics.set("LONG_ACCEL", accel);
        let mut f = self.dynamics.encode(s.freeze_dynamics_counter);
        if s.corrupt_dynamics {
            f.data_mut()[3] ^= 0x01;
        }
        if s.send_dynamics {
            self.plant.send(&f);
        }
    }

    fn send_driver(&mut self, now: u64) {
        let changed = self.sent_driver != Some(self.driver);
        if !(changed || now >= self.next_cruise_ns) {
            return;
        }
        self.cruise.set("REQUEST", self.driver.request);
        self.cruise.set("SET_SPEED", self.driver.set_speed_mps);
        // A DBC without STRUCTURE (tests/daemon_structure.rs) sends none.
        if self.cruise.codec.signal_index("STRUCTURE").is_some() {
            self.cruise.set("STRUCTURE", self.driver.structure);
        }
        let f = self.cruise.encode(false);
        if self.sensors.send_cruise {
            self.driver_node.send(&f);
            self.last_cruise_k = Some(self.k);
        }
        self.sent_driver = Some(self.driver);
        self.next_cruise_ns = now + CRUISE_PERIOD_NS;
    }
}
