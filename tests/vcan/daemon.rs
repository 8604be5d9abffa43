//! The daemon over vcan0 against a scripted peer (this test, acting as vehicle and driver):
//! engage, brake-pedal disengage, re-engage, stale input to the safe command, a foreign sender,
//! and SIGTERM (the last frame is the safe command, exit 0). Bounds are counted in imcd's own
//! ACTUATOR_CMD frames (one per loop period), so they hold whatever the VM's speed.

use std::process::Stdio;
use std::time::{Duration, Instant};

use imcd::can::bus::{Bus, BusEvent, BusRx};
use imcd::can::contract::fault;
use imcd::can::{Dbc, Frame, MessageCodec, RxFilter};

use super::support::{imcd_on_vcan0, open, run, send, Kill};

struct Peer {
    dbc: Dbc,
    counters: [u8; 3],
}

impl Peer {
    fn codec(&self, name: &str) -> &MessageCodec {
        self.dbc.message(name).expect("message in imcd.dbc")
    }
    fn encode(&mut self, k: usize, name: &str, vals: &[(&str, f64)]) -> Frame {
        let c = self.dbc.message(name).expect("message").clone();
        let f = c.encode_named(vals, self.counters[k]).expect("encode");
        self.counters[k] = c.next_counter(self.counters[k]);
        f
    }
    fn sensors(&mut self, speed: f64, brake: bool) -> [Frame; 2] {
        let w = self.encode(
            0,
            "WHEEL_SPEEDS",
            &[
                ("WHEEL_SPEED_FL", speed),
                ("WHEEL_SPEED_FR", speed),
                ("WHEEL_SPEED_RL", speed),
                ("WHEEL_SPEED_RR", speed),
            ],
        );
        let d = self.encode(
            1,
            "VEHICLE_DYNAMICS",
            &[
                ("VEHICLE_SPEED", speed),
                ("SLIP_RATIO", 0.0),
                ("LONG_ACCEL", 0.0),
                ("BRAKE_PRESSED", f64::from(u8::from(brake))),
            ],
        );
        [w, d]
    }
    fn cruise(&mut self, request: f64, set: f64) -> Frame {
        self.encode(
            2,
            "CRUISE_CMD",
            &[("REQUEST", request), ("STRUCTURE", 1.0), ("SET_SPEED", set)],
        )
    }
}

/// What imcd sent, decoded: (ACTIVE, THROTTLE_PCT, BRAKE_PCT) per command; status fault bits.
#[derive(Default)]
struct Seen {
    commands: Vec<(bool, f64, f64)>,
    faults: u16,
    state: u8,
}

/// imcd on vcan0 with the shipped config, the VM allowances, and `extra` env overrides; killed
/// when the test ends however it ends (a live child would keep the VM's output pipe open).
fn spawn_imcd(extra: &[(&str, &str)]) -> Kill {
    Kill(
        imcd_on_vcan0(env!("CARGO_BIN_EXE_imcd"))
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .envs(extra.iter().copied())
            .spawn()
            .expect("spawn imcd"),
    )
}

#[test]
fn daemon_engages_disengages_faults_and_stops_safely_on_vcan0() {
    run(async {
        let mut peer = Peer {
            dbc: Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).unwrap(),
            counters: [0; 3],
        };
        let act = peer.codec("ACTUATOR_CMD").clone();
        let st = peer.codec("IMCD_STATUS").clone();
        let ids = vec![
            imcd::can::bus::FrameId::standard(act.id()),
            imcd::can::bus::FrameId::standard(st.id()),
        ];
        let (tx, mut rx) = open("vcan0", RxFilter::Ids(ids)).split();
        let mut daemon = spawn_imcd(&[]);
        let child = &mut daemon.0;
        let mut seen = Seen::default();
        let (mut vals_a, mut vals_s) = (
            vec![0.0; act.signals().len()],
            vec![0.0; st.signals().len()],
        );
        let (ia, it, ib) = (
            act.signal_index("ACTIVE").unwrap(),
            act.signal_index("THROTTLE_PCT").unwrap(),
            act.signal_index("BRAKE_PCT").unwrap(),
        );
        let (is, ifb) = (
            st.signal_index("STATE").unwrap(),
            st.signal_index("FAULT_BITS").unwrap(),
        );

        // One scripted period: send what the script says, then collect imcd's frames for 10 ms.
        // Returns the number of ACTUATOR_CMD frames seen in that period.
        async fn period<R: BusRx>(
            rx: &mut R,
            seen: &mut Seen,
            act: &MessageCodec,
            st: &MessageCodec,
            va: &mut [f64],
            vs: &mut [f64],
            idx: (usize, usize, usize, usize, usize),
        ) {
            let end = tokio::time::Instant::now() + Duration::from_millis(10);
            while let Ok(Ok(ev)) = tokio::time::timeout_at(end, rx.recv()).await {
                if let BusEvent::Frame(r) = ev {
                    if r.frame.id() == act.id() && act.decode(&r.frame, va).is_ok() {
                        seen.commands.push((va[idx.0] >= 0.5, va[idx.1], va[idx.2]));
                    } else if r.frame.id() == st.id() && st.decode(&r.frame, vs).is_ok() {
                        seen.state = vs[idx.3] as u8;
                        seen.faults |= vs[idx.4] as u16;
                    }
                }
            }
        }
        let idx = (ia, it, ib, is, ifb);

        // Start-up: wait for imcd's first command (its design report takes a moment).
        let t0 = Instant::now();
        while seen.commands.is_empty() {
            assert!(
                t0.elapsed() < Duration::from_secs(60),
                "imcd sent no ACTUATOR_CMD within 60 s"
            );
            for f in peer.sensors(20.0, false) {
                send(&tx, &f);
            }
            if seen.commands.len() % 10 == 0 {
                send(&tx, &peer.cruise(0.0, 20.0));
            }
            period(&mut rx, &mut seen, &act, &st, &mut vals_a, &mut vals_s, idx).await;
        }
        assert!(
            !seen.commands.last().unwrap().0,
            "not active before any engage request"
        );

        // Runs `n` periods with the given driver inputs; returns the commands seen meanwhile.
        macro_rules! periods {
            ($n:expr, $req:expr, $set:expr, $brake:expr, $sensors:expr) => {{
                let from = seen.commands.len();
                for k in 0..$n {
                    if $sensors {
                        for f in peer.sensors(20.0, $brake) {
                            send(&tx, &f);
                        }
                    }
                    if k % 10 == 0 {
                        send(&tx, &peer.cruise($req, $set));
                    }
                    period(&mut rx, &mut seen, &act, &st, &mut vals_a, &mut vals_s, idx).await;
                }
                seen.commands[from..].to_vec()
            }};
        }

        // Healthy inputs, no request: Standby.
        periods!(50, 0.0, 20.0, false, true);
        // Engage at 21 m/s: active within a few periods, throttle rising (speed below set).
        let c = periods!(60, 1.0, 21.0, false, true);
        let first_active = c.iter().position(|x| x.0).expect("engaged");
        assert!(c[first_active..].iter().all(|x| x.0), "stays active: {c:?}");
        assert!(c.last().unwrap().1 > 0.0, "throttle to speed up: {c:?}");
        assert!(c.iter().all(|x| x.1 == 0.0 || x.2 == 0.0), "never both");
        // Brake pedal: the command that follows its first frame is inactive with no throttle.
        let c = periods!(20, 1.0, 21.0, true, true);
        let off = c
            .iter()
            .position(|x| !x.0)
            .expect("disengaged on the pedal");
        assert!(
            off <= 2,
            "disengaged within 2 periods of the pedal, took {off}: {c:?}"
        );
        assert!(c[off..].iter().all(|x| !x.0 && x.1 == 0.0));
        // Pedal released, REQUEST still held at engage: no re-engage without a fresh request.
        let c = periods!(30, 1.0, 21.0, false, true);
        assert!(
            c.iter().all(|x| !x.0),
            "a held request must not re-engage: {c:?}"
        );
        // A fresh request (none, then engage) re-engages.
        periods!(20, 0.0, 21.0, false, true);
        let c = periods!(40, 1.0, 21.0, false, true);
        assert!(c.last().unwrap().0, "re-engaged on a fresh request");

        // Stale input: stop the sensor frames. imcd must go inactive within stale_periods (30
        // here, see spawn_imcd) + fault_periods (3) of its own periods, plus 2 for delivery.
        let c = periods!(60, 1.0, 21.0, false, false);
        let off = c
            .iter()
            .position(|x| !x.0)
            .expect("safe command after stale input");
        assert!(
            off <= 30 + 3 + 2,
            "safe command {off} periods after the last sensor frame: {c:?}"
        );
        assert!(c[off..].iter().all(|x| !x.0 && x.1 == 0.0));
        periods!(15, 1.0, 21.0, false, true);
        assert!(
            seen.faults & fault::STALE_INPUT != 0,
            "status shows STALE_INPUT: {:#x}",
            seen.faults
        );
        assert_eq!(seen.state, 3, "supervisor in Fault");

        // A foreign sender on ACTUATOR_CMD's id: fault bit FOREIGN_SENDER.
        super::support::sh("cansend vcan0 100#0000000000000000");
        periods!(20, 0.0, 21.0, false, true);
        assert!(
            seen.faults & fault::FOREIGN_SENDER != 0,
            "status shows FOREIGN_SENDER: {:#x}",
            seen.faults
        );

        // SIGTERM: exit 0, and the last command is the safe one.
        // SAFETY: signalling our own child by pid.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(20);
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(
                Instant::now() < deadline,
                "imcd did not exit within 20 s of SIGTERM"
            );
            period(&mut rx, &mut seen, &act, &st, &mut vals_a, &mut vals_s, idx).await;
        };
        for _ in 0..10 {
            period(&mut rx, &mut seen, &act, &st, &mut vals_a, &mut vals_s, idx).await;
        }
        assert!(status.success(), "imcd exit status after SIGTERM: {status}");
        let last = *seen.commands.last().unwrap();
        assert!(
            !last.0 && last.1 == 0.0,
            "last frame is the safe command: {last:?}"
        );
    });
}

#[test]
fn frame_triggered_daemon_answers_each_vehicle_dynamics_frame() {
    run(async {
        let mut peer = Peer {
            dbc: Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).unwrap(),
            counters: [0; 3],
        };
        let act = peer.codec("ACTUATOR_CMD").clone();
        let (tx, mut rx) = open(
            "vcan0",
            RxFilter::Ids(vec![imcd::can::bus::FrameId::standard(act.id())]),
        )
        .split();
        let _daemon = spawn_imcd(&[("IMCD_LOOP__TRIGGER", "frame")]);
        // Give the daemon time to start (its design report), then count its answers.
        let mut vals = vec![0.0; act.signals().len()];
        let t0 = Instant::now();
        let mut commands = 0u32;
        let mut sent = 0u32;
        while t0.elapsed() < Duration::from_secs(60) && commands == 0 {
            for f in peer.sensors(20.0, false) {
                send(&tx, &f);
            }
            if let Ok(Ok(BusEvent::Frame(r))) =
                tokio::time::timeout(Duration::from_millis(10), rx.recv()).await
            {
                commands += u32::from(act.decode(&r.frame, &mut vals).is_ok());
            }
        }
        assert!(
            commands > 0,
            "imcd (frame trigger) answered nothing within 60 s"
        );
        // Now: 200 sensor pairs, 10 ms apart; every VEHICLE_DYNAMICS frame is answered by one
        // ACTUATOR_CMD (plus, when a frame is late, the deadline's own ticks: the staleness
        // window after a frame tick, then one per period until the next frame; in the 200 ms
        // after the last frame that is at most 1 + (200 - 50) / 10 = 16).
        commands = 0;
        for _ in 0..200 {
            for f in peer.sensors(20.0, false) {
                send(&tx, &f);
            }
            sent += 1;
            let end = tokio::time::Instant::now() + Duration::from_millis(10);
            while let Ok(Ok(ev)) = tokio::time::timeout_at(end, rx.recv()).await {
                if let BusEvent::Frame(r) = ev {
                    commands += u32::from(r.frame.id() == act.id());
                }
            }
        }
        let end = tokio::time::Instant::now() + Duration::from_millis(200);
        while let Ok(Ok(ev)) = tokio::time::timeout_at(end, rx.recv()).await {
            if let BusEvent::Frame(r) = ev {
                commands += u32::from(r.frame.id() == act.id());
            }
        }
        assert!(
            commands >= sent - 2 && commands <= sent + 10 + 16,
            "{commands} commands for {sent} VEHICLE_DYNAMICS frames"
        );
    });
}
