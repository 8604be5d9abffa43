//! Each emulator fault mode, from its shipped scenario (`scenarios/faults/*.toml`), has the
//! intended effect on the frames, checked with the codec and the receive-side monitor.

mod plant_support;

use imcd::can::{Dbc, DecodeError, RxConfig, RxEvent, RxMonitor};
use imcd::plant::{Emitted, PlantNode};
use plant_support::*;

const WS: u32 = 0x200;
const VD: u32 = 0x210;
const CRUISE: u32 = 0x110;
const ACT: u32 = 0x100;
/// The fault windows of the per-mode scenarios: [5 s, 6 s).
const A: u64 = 5 * S;
const B: u64 = 6 * S;

fn inside(e: &Emitted) -> bool {
    (A..B).contains(&e.t_ns)
}

fn counter(dbc: &Dbc, e: &Emitted) -> u8 {
    let m = dbc.message_by_id(e.frame.id(), false).unwrap();
    let mut v = vec![0.0; m.signals().len()];
    m.unpack(&e.frame, &mut v).unwrap().counter.unwrap()
}

/// Judges a stream with the receive-side monitor (as imcd would), returning its events.
fn judge(dbc: &Dbc, frames: &[Emitted]) -> Vec<(u64, RxEvent)> {
    let m = dbc.message_by_id(frames[0].frame.id(), false).unwrap();
    let mut mon = RxMonitor::new(RxConfig::for_message(m).unwrap());
    let mut v = vec![0.0; m.signals().len()];
    frames
        .iter()
        .map(|e| (e.t_ns, mon.observe(e.t_ns, &m.decode(&e.frame, &mut v))))
        .collect()
}

fn all_ok(dbc: &Dbc, frames: &[Emitted]) -> bool {
    judge(dbc, frames).iter().all(|(_, ev)| *ev == RxEvent::Ok)
}

fn run(rel: &str) -> imcd::plant::NodeOutput {
    run_offline(&scenario_file(rel)).1
}

#[test]
fn stop_one_message() {
    let dbc = dbc();
    let out = run("scenarios/faults/stop.toml");
    let ws = frames_of(&out, WS);
    assert!(ws.iter().all(|e| !inside(e)), "no WHEEL_SPEEDS in [5, 6) s");
    assert_eq!(ws.len(), 1200 - 100);
    assert!(ws.iter().any(|e| e.t_ns == A - 10 * MS) && ws.iter().any(|e| e.t_ns == B));
    // The sender was silent, not lossy: its counter resumes where it stopped.
    assert!(all_ok(&dbc, &ws[..500]));
    let (before, after) = (&ws[499], &ws[500]);
    assert_eq!((before.t_ns, after.t_ns), (A - 10 * MS, B));
    assert_eq!(counter(&dbc, after), (counter(&dbc, before) + 1) % 16);
    // The other messages are untouched.
    assert_eq!(frames_of(&out, VD).len(), 1200);
    assert!(all_ok(&dbc, &frames_of(&out, VD)));
    assert_eq!(
        frames_of(&out, CRUISE).iter().filter(|e| inside(e)).count(),
        10
    );
}

#[test]
fn stop_all_messages() {
    let out = run("scenarios/faults/stop-all.toml");
    for id in [WS, VD, CRUISE] {
        let f = frames_of(&out, id);
        assert!(f.iter().all(|e| !inside(e)), "{id:#x} silent in the window");
        assert!(f.iter().any(|e| e.t_ns >= B), "{id:#x} back after it");
    }
}

#[test]
fn stop_cruise_cmd() {
    let out = run("scenarios/faults/stop-cruise.toml");
    let c = frames_of(&out, CRUISE);
    assert!(c.iter().all(|e| !inside(e)));
    assert_eq!(
        frames_of(&out, WS).iter().filter(|e| inside(e)).count(),
        100
    );
}

#[test]
fn drop_a_fraction() {
    let dbc = dbc();
    let out = run("scenarios/faults/drop.toml");
    let vd = frames_of(&out, VD);
    let in_window = vd.iter().filter(|e| inside(e)).count();
    println!("drop 30 %: {in_window} of 100 frames sent in the window");
    // Binomial(100, 0.7): mean 70, sd 4.6; the seeded draw is fixed, the bound is ~4 sd.
    assert!((52..=88).contains(&in_window), "{in_window}");
    assert_eq!(vd.len(), 1100 + in_window);
    // Each lost frame used a counter value: the counter gaps between the frames that got
    // through add up to exactly the lost frames (4-bit counter: no run of 16 losses here).
    let mut lost = 0;
    for w in vd.windows(2) {
        let gap = (counter(&dbc, &w[1]) + 16 - counter(&dbc, &w[0])) % 16;
        assert!(gap >= 1);
        if gap > 1 {
            assert!(w[1].t_ns > A && w[1].t_ns <= B, "gap at {}", w[1].t_ns);
        }
        lost += usize::from(gap - 1);
    }
    assert_eq!(lost, 100 - in_window);
    // What imcd's receive monitor makes of it: counter jumps in the window, nothing else.
    let events = judge(&dbc, &vd);
    assert!(events
        .iter()
        .any(|(_, e)| matches!(e, RxEvent::CounterJump { .. })));
    assert!(events
        .iter()
        .all(|(_, e)| matches!(e, RxEvent::Ok | RxEvent::CounterJump { .. })));
    // Reproducible: same seed, same drops.
    assert_eq!(run("scenarios/faults/drop.toml").frames, out.frames);
    assert_eq!(frames_of(&out, WS).len(), 1200);
}

#[test]
fn freeze_the_counter() {
    let dbc = dbc();
    let out = run("scenarios/faults/freeze-counter.toml");
    let ws = frames_of(&out, WS);
    let window: Vec<&Emitted> = ws.iter().filter(|e| inside(e)).collect();
    assert_eq!(window.len(), 100);
    let c0 = counter(&dbc, window[0]);
    assert!(
        window.iter().all(|e| counter(&dbc, e) == c0),
        "one value throughout"
    );
    // CRCs stay valid: it is purely a counter fault.
    let m = dbc.message("WHEEL_SPEEDS").unwrap();
    let mut v = vec![0.0; m.signals().len()];
    assert!(ws.iter().all(|e| m.decode(&e.frame, &mut v).is_ok()));
    // Outside the window the counter runs on from the frozen value (+1 per frame generated).
    let after = ws.iter().find(|e| e.t_ns == B).unwrap();
    assert_eq!(counter(&dbc, after), (c0 + 100) % 16);
    // imcd's receive monitor sees repeats and invalidates the stream.
    let events = judge(&dbc, &ws);
    assert!(
        events
            .iter()
            .filter(|(_, e)| *e == RxEvent::CounterRepeat)
            .count()
            > 50
    );
    assert!(events
        .iter()
        .all(|(t, e)| *e == RxEvent::Ok || (A..=B).contains(t)));
}

#[test]
fn corrupt_the_crc() {
    let dbc = dbc();
    let out = run("scenarios/faults/corrupt-crc.toml");
    let m = dbc.message("VEHICLE_DYNAMICS").unwrap();
    let mut v = vec![0.0; m.signals().len()];
    let mut bad = 0;
    for e in frames_of(&out, VD) {
        let r = m.decode(&e.frame, &mut v);
        if inside(&e) {
            assert!(matches!(r, Err(DecodeError::Crc { .. })), "{r:?}");
            bad += 1;
        } else {
            assert!(r.is_ok(), "{r:?} at {}", e.t_ns);
        }
    }
    assert_eq!(bad, 100);
    assert!(all_ok(&dbc, &frames_of(&out, WS)));
}

#[test]
fn wrong_dlc() {
    let dbc = dbc();
    let out = run("scenarios/faults/wrong-dlc.toml");
    let m = dbc.message("WHEEL_SPEEDS").unwrap();
    let mut v = vec![0.0; m.signals().len()];
    let mut bad = 0;
    for e in frames_of(&out, WS) {
        if inside(&e) {
            assert_eq!(e.frame.len(), 7);
            assert_eq!(
                m.decode(&e.frame, &mut v),
                Err(DecodeError::WrongDlc {
                    expected: 8,
                    got: 7
                })
            );
            bad += 1;
        } else {
            assert_eq!(e.frame.len(), 8);
        }
    }
    assert_eq!(bad, 100);
}

#[test]
fn delay_frames() {
    let dbc = dbc();
    let out = run("scenarios/faults/delay.toml");
    let ws = frames_of(&out, WS);
    // Generated every 10 ms; those generated in [5, 6) s leave 50 ms late.
    assert!(
        ws.iter().all(|e| !(A..A + 50 * MS).contains(&e.t_ns)),
        "a 50 ms gap"
    );
    let first = ws.iter().position(|e| e.t_ns >= A).unwrap();
    assert_eq!(ws[first].t_ns, A + 50 * MS);
    assert_eq!(ws[first - 1].t_ns, A - 10 * MS);
    // Nothing lost or reordered: the counter runs on without a gap across the whole run.
    let events = judge(&dbc, &ws);
    assert!(events.iter().all(|(_, e)| *e == RxEvent::Ok), "{events:?}");
    assert_eq!(ws.len(), 1200);
    // The frames generated at 5.00..5.99 s leave at 5.05..6.04 s, one per 10 ms; the queue
    // then flushes the frames generated at 6.00..6.04 s at 6.04 s.
    for k in 0..100u64 {
        assert_eq!(ws[first + k as usize].t_ns, A + 50 * MS + k * 10 * MS);
    }
    assert_eq!(ws.iter().filter(|e| e.t_ns == B + 40 * MS).count(), 6);
    // Every message was delayed ("all").
    let vd = frames_of(&out, VD);
    assert!(vd.iter().all(|e| !(A..A + 50 * MS).contains(&e.t_ns)));
    let c = frames_of(&out, CRUISE);
    assert!(c.iter().any(|e| e.t_ns == A + 50 * MS));
}

#[test]
fn foreign_sender_uses_imcds_command_id() {
    let dbc = dbc();
    let out = run("scenarios/faults/foreign-sender.toml");
    let act = frames_of(&out, ACT);
    assert_eq!(act.len(), 100, "100 Hz for 1 s");
    assert!(act.iter().all(inside));
    for (k, e) in act.iter().enumerate() {
        assert_eq!(e.t_ns, A + k as u64 * 10 * MS);
        assert_eq!(signal(&dbc, &e.frame, "ACTIVE"), 1.0);
        assert_eq!(signal(&dbc, &e.frame, "THROTTLE_PCT"), 0.0);
    }
    assert!(
        all_ok(&dbc, &act),
        "well-formed frames: valid CRC and counter"
    );
}

#[test]
fn all_modes_in_sequence() {
    // faults.toml runs every mode once; each must leave its mark.
    let (node, out) = run_offline(&scenario_file("scenarios/faults.toml"));
    let f = node.stats().faults;
    println!("faults.toml: {f:?}");
    // stop WHEEL_SPEEDS 0.5 s: 50; stop all 0.5 s: 50 + 50 + 5 (CRUISE_CMD at 10 Hz);
    // stop CRUISE_CMD 1 s: 10.
    assert_eq!(f.stopped, 50 + 105 + 10);
    assert!(f.dropped > 0 && f.frozen == 50 && f.corrupted_crc == 50 && f.wrong_dlc == 50);
    assert!(f.delayed > 0 && f.foreign == 50);
    assert!(!frames_of(&out, ACT).is_empty());
}

#[test]
fn jump_the_counter() {
    let dbc = dbc();
    let out = run("scenarios/faults/jump-counter.toml");
    let ws = frames_of(&out, WS);
    assert_eq!(ws.len(), 1200, "nothing lost: only the counter jumps");
    for w in ws.windows(2) {
        let gap = (counter(&dbc, &w[1]) + 16 - counter(&dbc, &w[0])) % 16;
        let want = if inside(&w[1]) { 3 } else { 1 };
        assert_eq!(gap, want, "counter step at {} ns", w[1].t_ns);
    }
    // imcd's receive monitor sees jumps in the window (bar the frames that resynchronise it
    // after it went stale for want of a good frame) and nothing wrong outside it.
    let events = judge(&dbc, &ws);
    let mut jumps = 0;
    for (t, e) in &events {
        if (A..B).contains(t) {
            assert!(
                matches!(e, RxEvent::CounterJump { .. } | RxEvent::Ok),
                "{e:?} at {t}"
            );
            jumps += usize::from(*e != RxEvent::Ok);
        } else {
            assert_eq!(*e, RxEvent::Ok, "at {t}");
        }
    }
    assert!(jumps >= 75, "{jumps} of 100 frames judged a counter jump");
    assert!(all_ok(&dbc, &frames_of(&out, VD)));
}

/// VEHICLE_DYNAMICS frames whose CRC and counter check out but whose signal is out of the
/// DBC range exactly inside the window, with the given value there.
fn raw_fault(rel: &str, signal_name: &str, want: f64) {
    let dbc = dbc();
    let out = run(rel);
    let m = dbc.message("VEHICLE_DYNAMICS").unwrap();
    let i = m.signal_index(signal_name).unwrap();
    let mut v = vec![0.0; m.signals().len()];
    let vd = frames_of(&out, VD);
    assert_eq!(vd.len(), 1200);
    for e in &vd {
        let info = m
            .decode(&e.frame, &mut v)
            .expect("CRC and length stay valid");
        if inside(e) {
            assert_eq!(info.out_of_range, Some(i), "at {}", e.t_ns);
            assert!((v[i] - want).abs() < 1e-9, "{} at {}", v[i], e.t_ns);
        } else {
            assert_eq!(info.out_of_range, None, "at {}", e.t_ns);
        }
    }
    let events = judge(&dbc, &vd);
    assert!(events
        .iter()
        .all(|(t, e)| (A..B).contains(t) == matches!(e, RxEvent::Range(_))));
}

#[test]
fn raw_value_out_of_range_speed() {
    raw_fault("scenarios/faults/raw-speed.toml", "VEHICLE_SPEED", 655.35);
}

#[test]
fn raw_value_negative_slip() {
    raw_fault("scenarios/faults/raw-slip.toml", "SLIP_RATIO", -2.048);
}

#[test]
fn raw_value_faults_name_a_real_signal_and_a_raw_that_fits() {
    let base = std::fs::read_to_string(root().join("scenarios/faults/raw-slip.toml")).unwrap();
    for (from, to, what) in [
        (
            "signal = \"SLIP_RATIO\"",
            "signal = \"SLIP\"",
            "has no signal \"SLIP\"",
        ),
        (
            "raw = -2048",
            "raw = -2049",
            "does not fit SLIP_RATIO's 12-bit field",
        ),
        (
            "signal = \"SLIP_RATIO\"",
            "signal = \"CRC\"",
            "is the counter or CRC",
        ),
    ] {
        let s = scenario(&base.replace(from, to));
        let e = PlantNode::new(&s, &dbc()).unwrap_err().to_string();
        assert!(e.contains(what), "{e}");
    }
    let all = base.replace("message = \"VEHICLE_DYNAMICS\"", "message = \"all\"");
    let e = imcd::plant::Scenario::parse(&all, "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("fault[1].message"), "{e}");
    let jump = std::fs::read_to_string(root().join("scenarios/faults/jump-counter.toml")).unwrap();
    let e = imcd::plant::Scenario::parse(&jump.replace("step = 3", "step = 1"), "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("fault[1].step"), "{e}");
}
