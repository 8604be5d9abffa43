//! The controller structure per engagement over vcan0, imcd against a scripted peer (this test,
//! acting as vehicle and driver interface): an engage request with CRUISE_CMD.STRUCTURE = 0
//! runs 1-DOF and one with 1 runs 2-DOF, as IMCD_STATUS.ACTIVE_STRUCTURE shows; with a
//! configuration whose 2-DOF design is unstable, a request for 2-DOF is refused
//! (STRUCTURE_REFUSED in FAULT_BITS, never active) and 1-DOF still engages. Counted in the
//! peer's 10 ms periods, so the bounds hold whatever the VM's speed.

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use imcd::can::bus::{Bus, BusEvent, BusRx, BusTx, FrameId};
use imcd::can::contract::{active_structure, fault, state};
use imcd::can::{Dbc, Frame, MessageCodec, RxFilter};

use super::support::{imcd_on_vcan0, open, run, send, Kill};

/// The shipped `[control]` turned into the thesis's 1-DOF design, whose 2-DOF twin is unstable
/// with the full plant (as in tests/daemon_structure.rs).
const TWO_DOF_UNSTABLE: [(&str, &str); 7] = [
    ("IMCD_CONTROL__MODEL", "listing"),
    ("IMCD_CONTROL__STRUCTURE", "1dof"),
    ("IMCD_CONTROL__LAMBDA", "0.9"),
    ("IMCD_CONTROL__LAMBDA_D", "0.26"),
    ("IMCD_CONTROL__QD_RULE", "eq3.2"),
    ("IMCD_CONTROL__CANCEL", "all"),
    ("IMCD_CONTROL__QD_ORDER", "auto"),
];

/// imcd on vcan0 ([`imcd_on_vcan0`]) with `extra` overrides, and its log in `log`.
fn spawn_imcd(extra: &[(&str, &str)], log: &Path) -> Kill {
    Kill(
        imcd_on_vcan0(env!("CARGO_BIN_EXE_imcd"))
            .envs(extra.iter().copied())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).expect("log file"))
            .spawn()
            .expect("spawn imcd"),
    )
}

/// The peer: sends the vehicle's and the driver's frames, decodes imcd's.
struct Peer<T, R> {
    dbc: Dbc,
    counters: [u8; 3],
    tx: T,
    rx: R,
    act: MessageCodec,
    st: MessageCodec,
    /// Commands seen: ACTIVE per ACTUATOR_CMD.
    active: Vec<bool>,
    /// Status frames seen: (STATE, FAULT_BITS, ACTIVE_STRUCTURE).
    status: Vec<(u8, u16, u8)>,
    /// The driver interface: REQUEST, STRUCTURE, SET_SPEED.
    cruise: (f64, f64, f64),
}

impl<T: BusTx, R: BusRx> Peer<T, R> {
    fn encode(&mut self, k: usize, name: &str, vals: &[(&str, f64)]) -> Frame {
        let c = self.dbc.message(name).expect("message").clone();
        let f = c.encode_named(vals, self.counters[k]).expect("encode");
        self.counters[k] = c.next_counter(self.counters[k]);
        f
    }

    /// `n` periods of 10 ms: sensors at 20 m/s every period, CRUISE_CMD every 10th, imcd's
    /// frames collected.
    async fn periods(&mut self, n: usize) {
        for k in 0..n {
            let v = 20.0;
            let w = self.encode(
                0,
                "WHEEL_SPEEDS",
                &[
                    ("WHEEL_SPEED_FL", v),
                    ("WHEEL_SPEED_FR", v),
                    ("WHEEL_SPEED_RL", v),
                    ("WHEEL_SPEED_RR", v),
                ],
            );
            let d = self.encode(
                1,
                "VEHICLE_DYNAMICS",
                &[
                    ("VEHICLE_SPEED", v),
                    ("SLIP_RATIO", 0.0),
                    ("LONG_ACCEL", 0.0),
                    ("BRAKE_PRESSED", 0.0),
                ],
            );
            send(&self.tx, &w);
            send(&self.tx, &d);
            if k % 10 == 0 {
                let (req, structure, set) = self.cruise;
                let c = self.encode(
                    2,
                    "CRUISE_CMD",
                    &[
                        ("REQUEST", req),
                        ("STRUCTURE", structure),
                        ("SET_SPEED", set),
                    ],
                );
                send(&self.tx, &c);
            }
            let end = tokio::time::Instant::now() + Duration::from_millis(10);
            while let Ok(Ok(ev)) = tokio::time::timeout_at(end, self.rx.recv()).await {
                let BusEvent::Frame(r) = ev else { continue };
                let (act, st) = (&self.act, &self.st);
                if let Ok(v) = act.decode_named(&r.frame) {
                    let get = |n: &str| v.iter().find(|(s, _)| *s == n).map(|x| x.1);
                    self.active.push(get("ACTIVE") == Some(1.0));
                } else if let Ok(v) = st.decode_named(&r.frame) {
                    let get = |n: &str| v.iter().find(|(s, _)| *s == n).expect(n).1;
                    self.status.push((
                        get("STATE") as u8,
                        get("FAULT_BITS") as u16,
                        get("ACTIVE_STRUCTURE") as u8,
                    ));
                }
            }
        }
    }

    /// Periods until imcd's first command, at most 60 s (its start-up designs both structures).
    async fn wait_for_imcd(&mut self) {
        let t0 = Instant::now();
        while self.active.is_empty() {
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "imcd sent no ACTUATOR_CMD within 60 s"
            );
            self.periods(1).await;
        }
    }

    /// A fresh engage press with `structure` (REQUEST none for 20 periods, then engage for
    /// `hold` periods): the status frames seen while engaged.
    async fn engage(&mut self, structure: f64, hold: usize) -> Vec<(u8, u16, u8)> {
        self.cruise = (0.0, structure, 21.0);
        self.periods(20).await;
        let from = self.status.len();
        self.cruise = (1.0, structure, 21.0);
        self.periods(hold).await;
        self.status[from..].to_vec()
    }

    /// A cancel press, held 30 periods.
    async fn cancel(&mut self) {
        self.cruise = (2.0, self.cruise.1, 21.0);
        self.periods(30).await;
    }
}

fn peer() -> Peer<impl BusTx, impl BusRx> {
    let dbc = Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).unwrap();
    let act = dbc.message("ACTUATOR_CMD").unwrap().clone();
    let st = dbc.message("IMCD_STATUS").unwrap().clone();
    let ids = vec![FrameId::standard(act.id()), FrameId::standard(st.id())];
    let (tx, rx) = open("vcan0", RxFilter::Ids(ids)).split();
    Peer {
        dbc,
        counters: [0; 3],
        tx,
        rx,
        act,
        st,
        active: Vec::new(),
        status: Vec::new(),
        cruise: (0.0, 1.0, 20.0),
    }
}

/// Waits for the status frames of an engagement to settle on Active: the last one's fields.
fn settled(frames: &[(u8, u16, u8)]) -> (u8, u16, u8) {
    *frames.last().expect("status frames while engaged")
}

#[test]
fn structure_each_engage_runs_the_requested_structure_on_vcan0() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("imcd.log");
    run(async {
        let mut p = peer();
        let _imcd = spawn_imcd(&[], &log);
        p.wait_for_imcd().await;
        p.periods(50).await;
        assert!(!p.active.last().unwrap(), "not active before any engage");
        for (request, shown) in [
            (1.0, active_structure::TWO_DOF),
            (0.0, active_structure::ONE_DOF),
            (1.0, active_structure::TWO_DOF),
        ] {
            let s = p.engage(request, 60).await;
            let (st, faults, structure) = settled(&s);
            assert_eq!(
                (st, structure),
                (state::ACTIVE, shown),
                "STRUCTURE = {request}: {s:?}"
            );
            assert_eq!(faults & fault::STRUCTURE_REFUSED, 0, "{s:?}");
            assert!(p.active.last().unwrap(), "ACTUATOR_CMD active");
            p.cancel().await;
            let (st, _, structure) = *p.status.last().unwrap();
            assert_eq!((st, structure), (state::STANDBY, active_structure::NONE));
        }
    });
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("controller structures available: 2dof (control.structure) and 1dof"),
        "{text}"
    );
}

#[test]
fn structure_an_unavailable_one_is_refused_on_vcan0() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("imcd.log");
    run(async {
        let mut p = peer();
        let _imcd = spawn_imcd(&TWO_DOF_UNSTABLE, &log);
        p.wait_for_imcd().await;
        p.periods(50).await;
        let from = p.active.len();
        let s = p.engage(1.0, 60).await;
        assert!(
            p.active[from..].iter().all(|a| !a),
            "never active on a refused structure"
        );
        assert!(
            s.iter()
                .all(|&(st, _, a)| st == state::STANDBY && a == active_structure::NONE),
            "{s:?}"
        );
        assert!(
            s.iter().any(|&(_, f, _)| f & fault::STRUCTURE_REFUSED != 0),
            "STRUCTURE_REFUSED reported: {s:?}"
        );
        let s = p.engage(0.0, 60).await;
        assert_eq!(
            settled(&s),
            (state::ACTIVE, 0, active_structure::ONE_DOF),
            "{s:?}"
        );
    });
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("2dof is UNAVAILABLE"), "{text}");
    assert!(text.contains("STRUCTURE_REFUSED"), "{text}");
}
