//! The daemon's run time (`daemon::run::run_on`: the receive thread, the control thread, the
//! shutdown) over the in-memory bus, in real time: a feeder node sends the input frames from
//! its own thread, an observer (the same node) records what the daemon sends. Bus wrappers
//! inject what the in-memory bus cannot do by itself: a slow or panicking sender, receive
//! errors, a receiver that hangs its thread.
//!
//! Two tests need a process of their own (a real SIGTERM; a stderr pipe nobody reads): they
//! re-run this test binary on one `#[ignore]`d child test and judge its exit status.

use std::collections::VecDeque;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use imcd::can::mem::{Clock as MemClock, MemBus, MemControl, MemRx, MemTx, NodeConfig, TxFault};
use imcd::can::{
    BlockingRx, Bus, BusError, BusEvent, BusRx, BusState, BusStats, BusTx, Dbc, Frame, SendOutcome,
};
use imcd::daemon::config::{load_from, Config, DeadlineMissPolicy, Overrides, Trigger};
use imcd::daemon::control_loop::ControlLoop;
use imcd::daemon::health::LoopHealth as SharedHealth;
use imcd::daemon::loop_thread::LoopOptions;
use imcd::daemon::run::{run_on, RunError, RunReport};
use imcd::daemon::setup::prepare;

const MS: u64 = 1_000_000;
/// IMCD_STATUS FAULT_BITS bits used here (the bus contract's values).
const BUS_OFF_BIT: u16 = 1 << 5;
const BUS_DOWN_BIT: u16 = 1 << 6;
const LOOP_OVERRUN_BIT: u16 = 1 << 7;
const SEND_FAILED_BIT: u16 = 1 << 11;
const STATE_ACTIVE: u8 = 2;
const STATE_FAULT: u8 = 3;

/// The in-memory bus stamps frames with CLOCK_MONOTONIC, so receive times need no mapping.
struct Mono;
impl MemClock for Mono {
    fn now_ns(&self) -> u64 {
        imcd::daemon::clock::now_ns()
    }
}
fn same_clock(t_ns: u64) -> u64 {
    t_ns
}

struct Setup {
    cfg: Config,
    dbc: Dbc,
    lp: ControlLoop,
}

fn setup() -> Setup {
    let root = env!("CARGO_MANIFEST_DIR");
    let env = [(
        "IMCD_BUS__DBC_PATH".to_string(),
        format!("{root}/dbc/imcd.dbc"),
    )];
    let cfg = load_from(
        &std::path::PathBuf::from(format!("{root}/systemd/imcd.toml")),
        env,
        &Overrides::default(),
    )
    .expect("shipped config");
    let prepared = prepare(&cfg).expect("shipped design");
    let dbc = Dbc::from_file(format!("{root}/dbc/imcd.dbc")).expect("dbc");
    let lp = ControlLoop::new(&dbc, &prepared.structures, &prepared.setup).expect("loop");
    Setup { cfg, dbc, lp }
}

/// What the feeder sends; changed by the test while it runs.
struct Knobs {
    wheel: AtomicBool,
    dynamics: AtomicBool,
    cruise: AtomicBool,
    /// CRUISE_CMD.REQUEST.
    request: AtomicU8,
    /// CRUISE_CMD.SET_SPEED, cm/s.
    set_cmps: AtomicU64,
    /// Feeder period, us.
    period_us: AtomicU64,
    quit: AtomicBool,
}

/// The feeder/observer node and the daemon's node on one bus.
struct Sim {
    dbc: Dbc,
    bus: MemBus,
    knobs: Arc<Knobs>,
    feeder: Option<JoinHandle<()>>,
    feeder_tx: MemTx,
    watch: MemRx,
    seen: Vec<Obs>,
}

/// One frame the daemon sent, decoded.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Obs {
    Act {
        throttle_pct: f64,
        brake_pct: f64,
        active: bool,
    },
    Status {
        state: u8,
        faults: u16,
    },
}

impl Sim {
    fn new(dbc: &Dbc) -> Sim {
        let bus = MemBus::with_clock(Mono);
        let node = bus.node(NodeConfig {
            queue_len: 200_000,
            ..NodeConfig::default()
        });
        let (feeder_tx, watch) = node.split();
        let knobs = Arc::new(Knobs {
            wheel: AtomicBool::new(true),
            dynamics: AtomicBool::new(true),
            cruise: AtomicBool::new(true),
            request: AtomicU8::new(0),
            set_cmps: AtomicU64::new(2500),
            period_us: AtomicU64::new(10_000),
            quit: AtomicBool::new(false),
        });
        let mut sim = Sim {
            dbc: dbc.clone(),
            bus,
            knobs,
            feeder: None,
            feeder_tx,
            watch,
            seen: Vec::new(),
        };
        sim.start_feeder();
        sim
    }

    /// The daemon's node (take it before anything is sent that it must see).
    fn daemon_node(&self) -> imcd::can::mem::MemNode {
        self.bus.node(NodeConfig {
            queue_len: 200_000,
            ..NodeConfig::default()
        })
    }

    fn start_feeder(&mut self) {
        let (dbc, k, tx) = (self.dbc.clone(), self.knobs.clone(), self.feeder_tx.clone());
        self.feeder = Some(std::thread::spawn(move || {
            let enc = |name: &str, vals: &[(&str, f64)], c: u8| {
                dbc.message(name).unwrap().encode_named(vals, c).unwrap()
            };
            let (mut cw, mut cd, mut cc) = (0u8, 0u8, 0u8);
            let mut last_cruise: Option<(Instant, u8)> = None;
            let v = 20.0;
            while !k.quit.load(Ordering::Relaxed) {
                if k.wheel.load(Ordering::Relaxed) {
                    let s = [
                        ("WHEEL_SPEED_FL", v),
                        ("WHEEL_SPEED_FR", v),
                        ("WHEEL_SPEED_RL", v),
                        ("WHEEL_SPEED_RR", v),
                    ];
                    let _ = tx.try_send(&enc("WHEEL_SPEEDS", &s, cw));
                    cw = (cw + 1) % 16;
                }
                if k.dynamics.load(Ordering::Relaxed) {
                    let s = [
                        ("VEHICLE_SPEED", v),
                        ("SLIP_RATIO", 0.0),
                        ("LONG_ACCEL", 0.0),
                        ("BRAKE_PRESSED", 0.0),
                    ];
                    let _ = tx.try_send(&enc("VEHICLE_DYNAMICS", &s, cd));
                    cd = (cd + 1) % 16;
                }
                let req = k.request.load(Ordering::Relaxed);
                let due = last_cruise
                    .is_none_or(|(t, r)| t.elapsed() >= Duration::from_millis(100) || r != req);
                if k.cruise.load(Ordering::Relaxed) && due {
                    let set = k.set_cmps.load(Ordering::Relaxed) as f64 / 100.0;
                    let s = [
                        ("REQUEST", f64::from(req)),
                        ("STRUCTURE", 1.0),
                        ("SET_SPEED", set),
                    ];
                    let _ = tx.try_send(&enc("CRUISE_CMD", &s, cc));
                    cc = (cc + 1) % 16;
                    last_cruise = Some((Instant::now(), req));
                }
                std::thread::sleep(Duration::from_micros(k.period_us.load(Ordering::Relaxed)));
            }
        }));
    }

    /// Everything the daemon sent so far, decoded.
    fn collect(&mut self) -> &[Obs] {
        let act = self.dbc.message("ACTUATOR_CMD").unwrap().clone();
        let st = self.dbc.message("IMCD_STATUS").unwrap().clone();
        while let Some(ev) = self.watch.try_recv() {
            let BusEvent::Frame(r) = ev else { continue };
            let get = |v: &[(&str, f64)], n: &str| v.iter().find(|(k, _)| *k == n).unwrap().1;
            if r.frame.id() == act.id() {
                let v = act.decode_named(&r.frame).unwrap();
                self.seen.push(Obs::Act {
                    throttle_pct: get(&v, "THROTTLE_PCT"),
                    brake_pct: get(&v, "BRAKE_PCT"),
                    active: get(&v, "ACTIVE") == 1.0,
                });
            } else if r.frame.id() == st.id() {
                let v = st.decode_named(&r.frame).unwrap();
                self.seen.push(Obs::Status {
                    state: get(&v, "STATE") as u8,
                    faults: get(&v, "FAULT_BITS") as u16,
                });
            }
        }
        &self.seen
    }

    fn actuators(&mut self) -> Vec<(f64, f64, bool)> {
        self.collect()
            .iter()
            .filter_map(|o| match *o {
                Obs::Act {
                    throttle_pct,
                    brake_pct,
                    active,
                } => Some((throttle_pct, brake_pct, active)),
                _ => None,
            })
            .collect()
    }

    fn statuses(&mut self) -> Vec<(u8, u16)> {
        self.collect()
            .iter()
            .filter_map(|o| match *o {
                Obs::Status { state, faults } => Some((state, faults)),
                _ => None,
            })
            .collect()
    }

    /// Arms (inputs flowing), then presses engage at `set_mps` and waits until the daemon
    /// sends ACTIVE = 1. On a loaded machine the feeder thread can be late enough for an input
    /// to go stale and the press to be refused (rightly): then it presses again, 5 times at
    /// most.
    fn engage(&mut self, set_mps: f64) {
        self.knobs
            .set_cmps
            .store((set_mps * 100.0).round() as u64, Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(300));
        for _ in 0..5 {
            self.knobs.request.store(1, Ordering::Relaxed);
            let t = Instant::now();
            while t.elapsed() < Duration::from_millis(500) {
                if self.actuators().last().is_some_and(|a| a.2) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            self.knobs.request.store(0, Ordering::Relaxed);
            std::thread::sleep(Duration::from_millis(300));
        }
        let st = self.statuses();
        panic!("never engaged: {:?}", &st[st.len().saturating_sub(5)..]);
    }

    fn quit(&mut self) {
        self.knobs.quit.store(true, Ordering::Relaxed);
        if let Some(h) = self.feeder.take() {
            h.join().unwrap();
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        self.knobs.quit.store(true, Ordering::Relaxed);
    }
}

/// True when a decoded ACTUATOR_CMD is the shipped safe command (brake 0).
fn is_safe(a: (f64, f64, bool)) -> bool {
    a == (0.0, 0.0, false)
}

type RunResult = Result<RunReport, RunError>;

/// Starts the daemon over `bus` on a thread; returns its stop flag and its handle.
fn start<B: Bus>(
    lp: ControlLoop,
    opts: LoopOptions,
    bus: B,
) -> (Arc<AtomicBool>, JoinHandle<RunResult>) {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let h = std::thread::spawn(move || {
        run_on(bus, lp, &opts, same_clock, s, Arc::new(SharedHealth::new()))
    });
    (stop, h)
}

/// Waits at most `limit` for the run to end.
fn join_within(h: JoinHandle<RunResult>, limit: Duration) -> RunResult {
    let t = Instant::now();
    while !h.is_finished() {
        assert!(
            t.elapsed() < limit,
            "the daemon did not stop within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    h.join().expect("run_on does not panic")
}

// ---------------------------------------------------------------------------------------
// Bus wrappers
// ---------------------------------------------------------------------------------------

/// What a [`HookTx`] does before each send.
#[derive(Default)]
struct TxHooks {
    /// Sleep this long in every send, us.
    delay_us: AtomicU64,
    /// Panic in the next send.
    panic_next: AtomicBool,
}

#[derive(Clone)]
struct HookTx {
    inner: MemTx,
    hooks: Arc<TxHooks>,
}

impl BusTx for HookTx {
    fn try_send(&self, frame: &Frame) -> Result<SendOutcome, BusError> {
        let d = self.hooks.delay_us.load(Ordering::Relaxed);
        if d > 0 {
            std::thread::sleep(Duration::from_micros(d));
        }
        if self.hooks.panic_next.swap(false, Ordering::Relaxed) {
            panic!("injected panic in the sender");
        }
        self.inner.try_send(frame)
    }
    fn stats(&self) -> BusStats {
        self.inner.stats()
    }
}

/// A receiver that returns the queued errors first, then what the bus has.
struct HookRx {
    inner: MemRx,
    errors: Arc<Mutex<VecDeque<BusError>>>,
}

impl BusRx for HookRx {
    async fn recv(&mut self) -> Result<BusEvent, BusError> {
        let e = self.errors.lock().unwrap().pop_front();
        if let Some(e) = e {
            return Err(e);
        }
        self.inner.recv().await
    }
    fn stats(&self) -> BusStats {
        self.inner.stats()
    }
    fn blocking(&mut self) -> Option<&mut dyn BlockingRx> {
        Some(self)
    }
}

/// The same hooks when the control thread receives itself (frame mode).
impl BlockingRx for HookRx {
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        let e = self.errors.lock().unwrap().pop_front();
        if let Some(e) = e {
            return Err(e);
        }
        self.inner.recv_timeout(timeout)
    }
    fn queue_high_water(&self) -> u64 {
        self.inner.queue_high_water()
    }
}

struct HookBus<R> {
    tx: HookTx,
    rx: R,
}

impl<R: BusRx> Bus for HookBus<R> {
    type Tx = HookTx;
    type Rx = R;
    fn split(self) -> (HookTx, R) {
        (self.tx, self.rx)
    }
}

fn hooked(
    sim: &Sim,
) -> (
    HookBus<HookRx>,
    Arc<TxHooks>,
    Arc<Mutex<VecDeque<BusError>>>,
) {
    let (tx, rx) = sim.daemon_node().split();
    let hooks = Arc::new(TxHooks::default());
    let errors = Arc::new(Mutex::new(VecDeque::new()));
    let bus = HookBus {
        tx: HookTx {
            inner: tx,
            hooks: hooks.clone(),
        },
        rx: HookRx {
            inner: rx,
            errors: errors.clone(),
        },
    };
    (bus, hooks, errors)
}

fn io_error(errno: i32) -> BusError {
    BusError::Io {
        iface: "mem0".into(),
        op: "recv",
        source: std::io::Error::from_raw_os_error(errno),
    }
}

fn frame_mode(cfg: &Config) -> LoopOptions {
    LoopOptions {
        trigger: Trigger::Frame,
        ..LoopOptions::from_config(cfg)
    }
}

// ---------------------------------------------------------------------------------------
// Shutdown and the safe command
// ---------------------------------------------------------------------------------------

#[test]
fn stop_sends_the_safe_command_last() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), sim.daemon_node());
    sim.engage(25.0);
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Release);
    let report = join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    let acts = sim.actuators();
    assert!(
        acts.iter().any(|a| a.2 && a.0 > 0.0),
        "throttle while Active"
    );
    assert!(is_safe(*acts.last().unwrap()), "{:?}", acts.last());
    assert!(report.stats.ticks > 0);
}

/// Defect 5: on stop while braking, the brake is released along the envelope's ramp (at most
/// 1/fault_periods of it, or the down-rate's step if larger, per period), not in one step, and the safe command comes last.
#[test]
fn stop_while_braking_ramps_the_brake_off_then_sends_the_safe_command() {
    let s = setup();
    let n = s.cfg.safety.fault_periods;
    let mut sim = Sim::new(&s.dbc);
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), sim.daemon_node());
    sim.engage(15.0);
    std::thread::sleep(Duration::from_millis(1000));
    stop.store(true, Ordering::Release);
    join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    let acts = sim.actuators();
    let last_active = acts.iter().rposition(|a| a.2).expect("was Active");
    let braking = acts[last_active].1;
    assert!(braking > 1.0, "braking when stopped ({braking} %)");
    let tail: Vec<f64> = acts[last_active..].iter().map(|a| a.1).collect();
    let max_step = tail.windows(2).map(|w| w[0] - w[1]).fold(0.0, f64::max);
    // The release is linear over n periods but never slower than the brake's down-rate
    // (safety::limits::release): with the shaped set point the brake is still small 1 s in.
    let rate_step = s.cfg.safety.brake_rate_down_pct_s / s.cfg.run_loop.rate_hz;
    assert!(
        max_step <= (braking / f64::from(n)).max(rate_step) + 0.02,
        "brake released in steps of up to {max_step} % from {braking} % ({tail:?})"
    );
    assert!(is_safe(*acts.last().unwrap()), "{:?}", acts.last());
}

/// Defect 5: a full transmit queue at shutdown is retried for a bounded time.
#[test]
fn the_safe_command_is_retried_while_the_transmit_queue_is_full() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let node = sim.daemon_node();
    let ctl: MemControl = node.control();
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), node);
    sim.engage(25.0);
    ctl.set_tx_fault(Some(TxFault::QueueFull));
    stop.store(true, Ordering::Release);
    std::thread::sleep(Duration::from_millis(30));
    ctl.set_tx_fault(None);
    join_within(h, Duration::from_secs(2)).expect("sent within the retry time");
    sim.quit();
    let acts = sim.actuators();
    assert!(is_safe(*acts.last().unwrap()), "{:?}", acts.last());
}

/// Defect 5: a safe command that could not be sent is an error, not a "sent" line.
#[test]
fn a_safe_command_that_cannot_be_sent_ends_the_run_with_an_error() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let node = sim.daemon_node();
    let ctl = node.control();
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), node);
    sim.engage(25.0);
    ctl.set_tx_fault(Some(TxFault::QueueFull));
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(3));
    sim.quit();
    assert!(r.is_err(), "reported as sent: {r:?}");
}

/// Defect 5: every frame dropped for longer than the staleness window is SEND_FAILED: the
/// supervisor leaves Active, and the fault is latched when frames flow again.
#[test]
fn sustained_send_failures_are_a_send_failed_fault() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let node = sim.daemon_node();
    let ctl = node.control();
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), node);
    sim.engage(25.0);
    let before = sim.statuses().len();
    ctl.set_tx_fault(Some(TxFault::QueueFull));
    std::thread::sleep(Duration::from_millis(200));
    ctl.set_tx_fault(None);
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Release);
    join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    let after: Vec<(u8, u16)> = sim.statuses()[before..].to_vec();
    assert!(
        after.iter().any(|&(_, f)| f & SEND_FAILED_BIT != 0),
        "SEND_FAILED reported: {after:?}"
    );
    assert_eq!(after.last().unwrap().0, STATE_FAULT, "{after:?}");
    let acts = sim.actuators();
    assert!(is_safe(*acts.last().unwrap()));
}

/// Error path: loop.deadline_miss_policy = "exit" ends the run with an error, the safe
/// command last.
#[test]
fn deadline_miss_policy_exit_ends_the_run_with_the_safe_command_last() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (bus, hooks, _) = hooked(&sim);
    let opts = LoopOptions {
        policy: DeadlineMissPolicy::Exit,
        ..LoopOptions::from_config(&s.cfg)
    };
    let (_stop, h) = start(s.lp, opts, bus);
    sim.engage(25.0);
    hooks.delay_us.store(30_000, Ordering::Relaxed);
    let r = join_within(h, Duration::from_secs(5));
    sim.quit();
    assert!(matches!(r, Err(RunError::DeadlineMiss(_))), "{r:?}");
    assert!(is_safe(*sim.actuators().last().unwrap()));
}

/// Defect 4: a panic on the loop thread still ends with the safe command, and is an error
/// (a non-zero exit, so systemd's Restart=on-failure restarts the daemon).
#[test]
fn a_panic_on_the_loop_thread_sends_the_safe_command_and_is_an_error() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (bus, hooks, _) = hooked(&sim);
    let (_stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), bus);
    sim.engage(25.0);
    std::thread::sleep(Duration::from_millis(200));
    hooks.panic_next.store(true, Ordering::Relaxed);
    let r = join_within(h, Duration::from_secs(2));
    sim.quit();
    assert!(r.is_err(), "a panic ended the run as {r:?}");
    let acts = sim.actuators();
    assert!(acts.iter().any(|a| a.2 && a.0 > 0.0));
    assert!(is_safe(*acts.last().unwrap()), "{:?}", acts.last());
}

// ---------------------------------------------------------------------------------------
// Frame trigger
// ---------------------------------------------------------------------------------------

/// Defect 1: the trigger frame stops while other frames keep coming every 5 ms: the loop
/// still ticks (stale fault, the safe command), it does not freeze on the last command.
#[test]
fn frame_trigger_ticks_on_its_deadline_when_the_trigger_frame_stops() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (stop, h) = start(s.lp, frame_mode(&s.cfg), sim.daemon_node());
    sim.engage(25.0);
    std::thread::sleep(Duration::from_millis(200));
    let acts = sim.actuators();
    assert!(acts.last().unwrap().2 && acts.last().unwrap().0 > 0.0);
    let before = acts.len();
    sim.knobs.period_us.store(5_000, Ordering::Relaxed);
    sim.knobs.dynamics.store(false, Ordering::Relaxed);
    std::thread::sleep(Duration::from_secs(1));
    let acts = sim.actuators();
    let during = &acts[before..];
    // Not a timing figure: one frame per staleness window would be 20; none is the defect.
    assert!(during.len() >= 20, "{} frames in 1 s", during.len());
    assert!(is_safe(*during.last().unwrap()), "{:?}", during.last());
    stop.store(true, Ordering::Release);
    join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    assert!(sim
        .statuses()
        .iter()
        .any(|&(st, f)| st == STATE_FAULT && f & 1 != 0));
}

/// Defect 1: the frame-triggered loop keeps its timing record.
#[test]
fn frame_trigger_fills_the_timing_histograms() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (stop, h) = start(s.lp, frame_mode(&s.cfg), sim.daemon_node());
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    let ticks = r.stats.ticks;
    assert!(ticks > 0);
    assert_eq!(r.stats.lateness.count(), ticks);
    assert_eq!(r.stats.compute.count(), ticks);
}

/// Defect 1: overrun supervision applies in frame mode: a loop that cannot keep up is a
/// LOOP_OVERRUN fault.
#[test]
fn frame_trigger_supervises_overruns() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (bus, hooks, _) = hooked(&sim);
    let (stop, h) = start(s.lp, frame_mode(&s.cfg), bus);
    sim.engage(25.0);
    hooks.delay_us.store(30_000, Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(500));
    hooks.delay_us.store(0, Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(200));
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(3)).expect("a clean stop");
    sim.quit();
    assert!(r.stats.overruns > 0);
    let st = sim.statuses();
    assert!(
        st.iter()
            .any(|&(s, f)| s == STATE_FAULT && f & LOOP_OVERRUN_BIT != 0),
        "{st:?}"
    );
}

/// Defect 1: in frame mode too, loop.deadline_miss_policy = "exit" ends the run.
#[test]
fn frame_trigger_deadline_miss_policy_exit_ends_the_run() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (bus, hooks, _) = hooked(&sim);
    let opts = LoopOptions {
        policy: DeadlineMissPolicy::Exit,
        ..frame_mode(&s.cfg)
    };
    let (stop, h) = start(s.lp, opts, bus);
    sim.engage(25.0);
    hooks.delay_us.store(30_000, Ordering::Relaxed);
    let t = Instant::now();
    while !h.is_finished() && t.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(10));
    }
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(5));
    sim.quit();
    assert!(matches!(r, Err(RunError::DeadlineMiss(_))), "{r:?}");
    assert!(is_safe(*sim.actuators().last().unwrap()));
}

/// Frame mode receives on the control thread (no receive thread): with every input frame
/// gone, the wait still ends at each deadline, so the loop ticks every period, faults on
/// stale input and sends the safe command.
#[test]
fn frame_trigger_receiving_itself_ticks_every_period_when_every_frame_stops() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (stop, h) = start(s.lp, frame_mode(&s.cfg), sim.daemon_node());
    sim.engage(25.0);
    std::thread::sleep(Duration::from_millis(200));
    let before = sim.actuators().len();
    for k in [&sim.knobs.wheel, &sim.knobs.dynamics, &sim.knobs.cruise] {
        k.store(false, Ordering::Relaxed);
    }
    std::thread::sleep(Duration::from_secs(1));
    let acts = sim.actuators();
    let during = &acts[before..];
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    assert!(
        r.inline_receive,
        "frame mode over the in-memory bus receives inline"
    );
    // Not a timing figure: one tick per period would be 100; none is the defect.
    assert!(during.len() >= 20, "{} frames in 1 s", during.len());
    assert!(is_safe(*during.last().unwrap()), "{:?}", during.last());
    assert!(sim
        .statuses()
        .iter()
        .any(|&(st, f)| st == STATE_FAULT && f & 1 != 0));
}

/// One WHEEL_SPEEDS frame (all wheels at 20 m/s, counter 0), to inject in bulk.
fn wheel_speeds_frame(dbc: &Dbc) -> imcd::can::Frame {
    dbc.message("WHEEL_SPEEDS")
        .unwrap()
        .encode_named(
            &[
                ("WHEEL_SPEED_FL", 20.0),
                ("WHEEL_SPEED_FR", 20.0),
                ("WHEEL_SPEED_RL", 20.0),
                ("WHEEL_SPEED_RR", 20.0),
            ],
            0,
        )
        .unwrap()
}

/// Frame mode: a trigger-ID frame that fails its CRC carries no new speed, so it must not
/// tick the loop (else a faulty node sets the loop's rate). 200 corrupted VEHICLE_DYNAMICS
/// frames 1 ms apart: with the defect, up to 200 extra ticks and commands.
#[test]
fn frame_trigger_does_not_tick_on_corrupted_trigger_frames() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (stop, h) = start(s.lp, frame_mode(&s.cfg), sim.daemon_node());
    sim.engage(25.0);
    std::thread::sleep(Duration::from_millis(200));
    let before = sim.actuators().len();
    let tx = sim.feeder_tx.clone();
    let vals = [
        ("VEHICLE_SPEED", 20.0),
        ("SLIP_RATIO", 0.0),
        ("LONG_ACCEL", 0.0),
        ("BRAKE_PRESSED", 0.0),
    ];
    for c in 0..200u8 {
        let mut f = s
            .dbc
            .message("VEHICLE_DYNAMICS")
            .unwrap()
            .encode_named(&vals, c % 16)
            .unwrap();
        f.data_mut()[0] ^= 0x55;
        tx.try_send(&f).unwrap();
        // Spaced out: a burst queued behind one trigger gets one tick (the rest are overruns).
        std::thread::sleep(Duration::from_millis(1));
    }
    let sent = sim.actuators().len() - before;
    stop.store(true, Ordering::Release);
    join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    // Not a timing figure: one tick per 10 ms period over the >= 200 ms of the burst is 20-40
    // (more when the machine stretches the burst), one per bad frame 200 or more.
    assert!(
        sent < 120,
        "{sent} commands during the burst: corrupted trigger frames ticked the loop"
    );
}

/// Frame mode, receiving inline: a bus-off event and receive errors saying the interface is
/// gone reach the envelope (BUS_OFF, then BUS_DOWN on the deadline ticks while no frame
/// comes), and BUS_DOWN clears when frames flow again.
#[test]
fn frame_trigger_receiving_itself_reports_bus_off_and_bus_down() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let node = sim.daemon_node();
    let ctl = node.control();
    let (tx, rx) = node.split();
    let errors = Arc::new(Mutex::new(VecDeque::new()));
    let bus = HookBus {
        tx: HookTx {
            inner: tx,
            hooks: Arc::new(TxHooks::default()),
        },
        rx: HookRx {
            inner: rx,
            errors: errors.clone(),
        },
    };
    let (stop, h) = start(s.lp, frame_mode(&s.cfg), bus);
    sim.engage(25.0);
    let before = sim.statuses().len();
    assert!(ctl.inject(BusEvent::State(BusState::BusOff)));
    std::thread::sleep(Duration::from_millis(300));
    let off = sim.statuses()[before..].to_vec();
    assert!(ctl.inject(BusEvent::State(BusState::Active)));
    std::thread::sleep(Duration::from_millis(200));
    let before = sim.statuses().len();
    // Gone for about 300 ms (each error is followed by a 10 ms back-off), then frames again.
    errors
        .lock()
        .unwrap()
        .extend((0..30).map(|_| io_error(libc::ENODEV)));
    std::thread::sleep(Duration::from_millis(800));
    let down = sim.statuses()[before..].to_vec();
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    assert!(r.inline_receive);
    assert!(
        off.iter().any(|&(_, f)| f & BUS_OFF_BIT != 0),
        "BUS_OFF reported: {off:?}"
    );
    let first_down = down
        .iter()
        .position(|&(_, f)| f & BUS_DOWN_BIT != 0)
        .unwrap_or_else(|| panic!("BUS_DOWN reported: {down:?}"));
    assert!(
        down[first_down..]
            .iter()
            .any(|&(_, f)| f & BUS_DOWN_BIT == 0),
        "BUS_DOWN clears: {down:?}"
    );
}

/// Frame mode, receiving inline: the queue between the bus and the controller is the
/// transport's own; when the loop stalls it fills, overflows and the drops are counted, and
/// its high-water mark is the queue's length.
#[test]
fn frame_trigger_receiving_itself_counts_receive_queue_drops() {
    const QUEUE: usize = 64;
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let node = sim.bus.node(NodeConfig {
        queue_len: QUEUE,
        ..NodeConfig::default()
    });
    let ctl = node.control();
    let (tx, rx) = node.split();
    let hooks = Arc::new(TxHooks::default());
    let bus = HookBus {
        tx: HookTx {
            inner: tx,
            hooks: hooks.clone(),
        },
        rx,
    };
    let (stop, h) = start(s.lp, frame_mode(&s.cfg), bus);
    sim.engage(25.0);
    // The loop stalls in a send for 300 ms while 500 frames arrive.
    hooks.delay_us.store(300_000, Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(30));
    hooks.delay_us.store(0, Ordering::Relaxed);
    let f = wheel_speeds_frame(&s.dbc);
    for _ in 0..500 {
        ctl.inject(BusEvent::Frame(imcd::can::Received { frame: f, t_ns: 1 }));
    }
    std::thread::sleep(Duration::from_millis(500));
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    assert!(r.inline_receive);
    assert!(
        r.rx_dropped >= 500 - QUEUE as u64,
        "{} dropped",
        r.rx_dropped
    );
    assert_eq!(r.rx_queue_hw, QUEUE as u64);
}

// ---------------------------------------------------------------------------------------
// Receive errors and bus state
// ---------------------------------------------------------------------------------------

/// Defect 10: a transient receive error is not the bus going down.
#[test]
fn a_transient_receive_error_does_not_fault() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (bus, _, errors) = hooked(&sim);
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), bus);
    sim.engage(25.0);
    errors.lock().unwrap().push_back(io_error(libc::EINTR));
    std::thread::sleep(Duration::from_millis(300));
    let acts = sim.actuators();
    stop.store(true, Ordering::Release);
    join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    assert!(acts.last().unwrap().2, "still Active: {:?}", acts.last());
}

/// Defect 10: after the interface was gone (BUS_DOWN), frames flowing again clear the fault
/// bit (a fresh engage is needed to leave Fault, as for any fault).
#[test]
fn bus_down_from_a_receive_error_recovers_when_frames_flow_again() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (bus, _, errors) = hooked(&sim);
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), bus);
    sim.engage(25.0);
    let before = sim.statuses().len();
    errors.lock().unwrap().push_back(io_error(libc::ENODEV));
    std::thread::sleep(Duration::from_millis(500));
    let statuses = sim.statuses()[before..].to_vec();
    stop.store(true, Ordering::Release);
    join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    let first_down = statuses
        .iter()
        .position(|&(_, f)| f & BUS_DOWN_BIT != 0)
        .unwrap_or_else(|| panic!("BUS_DOWN reported: {statuses:?}"));
    assert!(
        statuses[first_down..]
            .iter()
            .any(|&(_, f)| f & BUS_DOWN_BIT == 0),
        "BUS_DOWN clears: {statuses:?}"
    );
}

/// Defect 10: a bus-state change behind a full receive channel is not lost with the frames.
#[test]
fn a_bus_state_event_is_never_dropped_by_a_full_channel() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let node = sim.daemon_node();
    let ctl = node.control();
    let (tx, rx) = node.split();
    let hooks = Arc::new(TxHooks::default());
    let bus = HookBus {
        tx: HookTx {
            inner: tx,
            hooks: hooks.clone(),
        },
        rx,
    };
    let (stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), bus);
    sim.engage(25.0);
    let before = sim.statuses().len();
    // The loop stalls in a send for 300 ms while 6000 frames (more than the channel holds)
    // and then a bus-off arrive.
    hooks.delay_us.store(300_000, Ordering::Relaxed);
    std::thread::sleep(Duration::from_millis(20));
    hooks.delay_us.store(0, Ordering::Relaxed);
    let f = wheel_speeds_frame(&s.dbc);
    for _ in 0..6000 {
        ctl.inject(BusEvent::Frame(imcd::can::Received { frame: f, t_ns: 1 }));
    }
    assert!(ctl.inject(BusEvent::State(BusState::BusOff)));
    std::thread::sleep(Duration::from_millis(600));
    stop.store(true, Ordering::Release);
    join_within(h, Duration::from_secs(2)).expect("a clean stop");
    sim.quit();
    let after = sim.statuses()[before..].to_vec();
    assert!(
        after.iter().any(|&(_, f)| f & BUS_OFF_BIT != 0),
        "BUS_OFF reported: {after:?}"
    );
}

/// A receiver that panics once `armed` is set (a bug in a transport).
struct PanicRx {
    inner: MemRx,
    armed: Arc<AtomicBool>,
}
impl BusRx for PanicRx {
    async fn recv(&mut self) -> Result<BusEvent, BusError> {
        let ev = self.inner.recv().await;
        assert!(
            !self.armed.load(Ordering::Relaxed),
            "injected panic in the receiver"
        );
        ev
    }
    fn stats(&self) -> BusStats {
        self.inner.stats()
    }
}

/// Defect 10: a receive thread that dies ends the run (the safe command last, an error so
/// systemd restarts the daemon) instead of leaving a loop that can no longer see the bus.
#[test]
fn a_dead_receive_thread_ends_the_run_with_the_safe_command_and_an_error() {
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (tx, rx) = sim.daemon_node().split();
    let armed = Arc::new(AtomicBool::new(false));
    let bus = HookBus {
        tx: HookTx {
            inner: tx,
            hooks: Arc::new(TxHooks::default()),
        },
        rx: PanicRx {
            inner: rx,
            armed: armed.clone(),
        },
    };
    let (_stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), bus);
    sim.engage(25.0);
    armed.store(true, Ordering::Relaxed);
    let r = join_within(h, Duration::from_secs(3));
    sim.quit();
    assert!(matches!(r, Err(RunError::ReceiveEnded)), "{r:?}");
    assert!(is_safe(*sim.actuators().last().unwrap()));
}

// ---------------------------------------------------------------------------------------
// In a child process
// ---------------------------------------------------------------------------------------

/// Runs the `#[ignore]`d test `name` of this binary in a child process with stdout and
/// stderr piped; the stderr pipe is not read until the child ended. Fails after `limit`.
fn run_child(name: &str, limit: Duration) {
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new(exe)
        .args(["--ignored", "--exact", name, "--test-threads=1"])
        .env("IMCD_DAEMON_RUN_CHILD", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    match status {
        None => panic!("{name}: no end within {limit:?}\n{text}"),
        Some(s) => assert!(
            s.success() && text.contains("1 passed"),
            "{name}: {s}\n{text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        ),
    }
}

/// A receiver that blocks its thread for good (a hung driver): the receive thread is dead.
struct HungRx;
impl BusRx for HungRx {
    #[allow(clippy::empty_loop)]
    async fn recv(&mut self) -> Result<BusEvent, BusError> {
        loop {
            std::thread::park();
        }
    }
    fn stats(&self) -> BusStats {
        BusStats::default()
    }
}

/// Defect 10: SIGTERM stops the daemon even when the receive thread is dead.
#[test]
fn sigterm_stops_the_daemon_with_a_dead_receive_thread() {
    run_child(
        "child_sigterm_with_a_hung_receiver",
        Duration::from_secs(20),
    );
}

#[test]
#[ignore = "run in a child process by sigterm_stops_the_daemon_with_a_dead_receive_thread"]
fn child_sigterm_with_a_hung_receiver() {
    assert!(std::env::var_os("IMCD_DAEMON_RUN_CHILD").is_some());
    imcd::daemon::shutdown::install().unwrap();
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    let (tx, _rx) = sim.daemon_node().split();
    let hooks = Arc::new(TxHooks::default());
    let bus = HookBus {
        tx: HookTx { inner: tx, hooks },
        rx: HungRx,
    };
    let (_stop, h) = start(s.lp, LoopOptions::from_config(&s.cfg), bus);
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: raising a signal whose handler was just installed.
    unsafe { libc::raise(libc::SIGTERM) };
    let r = join_within(h, Duration::from_secs(3));
    sim.quit();
    assert!(r.is_ok(), "{r:?}");
    assert!(is_safe(*sim.actuators().last().unwrap()));
}

/// Defect 7: a log writer that blocks (a stderr pipe nobody reads) cannot stall the loop.
#[test]
fn a_blocked_stderr_cannot_delay_a_tick() {
    run_child("child_blocked_stderr", Duration::from_secs(20));
}

#[test]
#[ignore = "run in a child process by a_blocked_stderr_cannot_delay_a_tick"]
fn child_blocked_stderr() {
    assert!(std::env::var_os("IMCD_DAEMON_RUN_CHILD").is_some());
    // Fill the stderr pipe: from here on every write to it blocks.
    // SAFETY: fcntl and write on fd 2 with a valid buffer.
    unsafe {
        let fl = libc::fcntl(2, libc::F_GETFL);
        libc::fcntl(2, libc::F_SETFL, fl | libc::O_NONBLOCK);
        let buf = [b'x'; 4096];
        while libc::write(2, buf.as_ptr().cast(), buf.len()) > 0 {}
        libc::fcntl(2, libc::F_SETFL, fl);
    }
    let _guard = imcd::daemon::logging::init(imcd::daemon::config::LogFormat::Plain, 2).unwrap();
    // More lines than the writer's queue holds: the daemon below logs into a full queue.
    for i in 0..10_000 {
        tracing::info!(i, "filler");
    }
    let s = setup();
    let mut sim = Sim::new(&s.dbc);
    // A "loop timing" line every tick.
    let opts = LoopOptions {
        report_every_ns: MS,
        ..LoopOptions::from_config(&s.cfg)
    };
    let (stop, h) = start(s.lp, opts, sim.daemon_node());
    std::thread::sleep(Duration::from_secs(1));
    let n = sim.actuators().len();
    stop.store(true, Ordering::Release);
    let r = join_within(h, Duration::from_secs(3));
    sim.quit();
    // Not a timing figure: 100 would be on time; a stalled loop sends one or none.
    assert!(n >= 50, "{n} ACTUATOR_CMD frames in 1 s");
    assert!(r.is_ok(), "{r:?}");
    assert!(imcd::daemon::logging::dropped_lines() > 0);
}

#[test]
fn status_states_used_here_are_the_contracts() {
    use imcd::safety::State;
    assert_eq!(State::Active.code(), STATE_ACTIVE);
    assert_eq!(State::Fault.code(), STATE_FAULT);
}
