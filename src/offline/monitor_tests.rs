use super::*;
use crate::can::{Frame, Received};

const MS: u64 = 1_000_000;
const T0: u64 = 1_000_000 * MS;

fn dbc() -> Dbc {
    Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).unwrap()
}

fn frame(dbc: &Dbc, name: &str, vals: &[(&str, f64)], counter: u8) -> Frame {
    dbc.message(name)
        .unwrap()
        .encode_named(vals, counter)
        .unwrap()
}

fn at(frame: Frame, t_ns: u64) -> Received {
    Received { frame, t_ns }
}

fn status(dbc: &Dbc, state: u8, faults: u16, error: f64, late_us: f64) -> Frame {
    frame(
        dbc,
        "IMCD_STATUS",
        &[
            ("STATE", f64::from(state)),
            ("FAULT_BITS", f64::from(faults)),
            ("LOOP_OVERRUNS", 2.0),
            ("SPEED_ERROR", error),
            ("LOOP_LATENESS_US", late_us),
            ("TRACTION_REDUCTION_PCT", 0.0),
            ("ACTIVE_STRUCTURE", if state == 2 { 2.0 } else { 0.0 }),
        ],
        0,
    )
}

fn wheels(dbc: &Dbc, v: f64, counter: u8) -> Frame {
    frame(
        dbc,
        "WHEEL_SPEEDS",
        &[
            ("WHEEL_SPEED_FL", v),
            ("WHEEL_SPEED_FR", v),
            ("WHEEL_SPEED_RL", v),
            ("WHEEL_SPEED_RR", v),
        ],
        counter,
    )
}

fn dynamics(dbc: &Dbc, v: f64, counter: u8) -> Frame {
    frame(
        dbc,
        "VEHICLE_DYNAMICS",
        &[
            ("VEHICLE_SPEED", v),
            ("SLIP_RATIO", 0.0),
            ("LONG_ACCEL", 0.0),
            ("BRAKE_PRESSED", 0.0),
        ],
        counter,
    )
}

fn cruise(dbc: &Dbc, set: f64, counter: u8) -> Frame {
    frame(
        dbc,
        "CRUISE_CMD",
        &[("REQUEST", 1.0), ("STRUCTURE", 1.0), ("SET_SPEED", set)],
        counter,
    )
}

fn actuator(dbc: &Dbc, throttle: f64, brake: f64) -> Frame {
    frame(
        dbc,
        "ACTUATOR_CMD",
        &[
            ("ACTIVE", 1.0),
            ("THROTTLE_PCT", throttle),
            ("BRAKE_PCT", brake),
        ],
        0,
    )
}

/// A healthy bus: every consumed message at its rate for 100 ms, then one status frame.
fn healthy(dbc: &Dbc, m: &mut Monitor) {
    for k in 0..10u8 {
        let t = T0 + u64::from(k) * 10 * MS;
        m.observe(&at(wheels(dbc, 19.8, k), t));
        m.observe(&at(dynamics(dbc, 19.8, k), t + MS));
    }
    m.observe(&at(cruise(dbc, 20.0, 0), T0 + 50 * MS));
    m.observe(&at(actuator(dbc, 12.5, 0.0), T0 + 95 * MS));
    m.observe(&at(status(dbc, 2, 0, 0.2, 150.0), T0 + 95 * MS));
}

#[test]
fn a_healthy_bus_renders_state_speeds_command_and_valid_messages() {
    let dbc = dbc();
    let mut m = Monitor::new(&dbc).unwrap();
    assert!(!m.complete());
    healthy(&dbc, &mut m);
    assert!(m.complete());
    let text = m.render(T0 + 100 * MS);
    let expected = "\
state        active (status 0.005 s ago)
structure    2-DOF
set speed    20.00 m/s
speed        19.80 m/s
error        +0.20 m/s
command      throttle 12.50 % (active)
faults       none
lateness     150 us (overruns 2)
message                  age  valid    last
CRUISE_CMD           0.050 s  yes      ok
WHEEL_SPEEDS         0.010 s  yes      ok
VEHICLE_DYNAMICS     0.009 s  yes      ok
";
    assert_eq!(text, expected);
}

#[test]
fn brake_faults_a_stale_and_a_crc_bad_message_are_shown() {
    let dbc = dbc();
    let mut m = Monitor::new(&dbc).unwrap();
    healthy(&dbc, &mut m);
    // VEHICLE_DYNAMICS keeps coming but three frames in a row fail their CRC (a data bit
    // flipped after encoding): the bucket trips while the last good frame is still fresh
    // (30 ms ago, the limit). WHEEL_SPEEDS stopped after T0 + 90 ms: stale past 30 ms.
    for k in 10..13u8 {
        let mut f = dynamics(&dbc, 19.8, k);
        f.data_mut()[3] ^= 0x01;
        m.observe(&at(f, T0 + u64::from(k) * 10 * MS + MS));
    }
    m.observe(&at(actuator(&dbc, 0.0, 30.0), T0 + 110 * MS));
    let faults = FaultBits::STALE_INPUT | FaultBits::CRC;
    m.observe(&at(
        status(&dbc, 3, faults.bits(), -1.5, 6350.0),
        T0 + 115 * MS,
    ));
    let text = m.render(T0 + 121 * MS);
    let expected = "\
state        fault (status 0.006 s ago)
structure    none
set speed    20.00 m/s
speed        19.80 m/s
error        -1.50 m/s
command      brake 30.00 % (active)
faults       STALE_INPUT|CRC
lateness     6350 us (overruns 2)
message                  age  valid    last
CRUISE_CMD           0.071 s  yes      ok
WHEEL_SPEEDS         0.031 s  stale    ok
VEHICLE_DYNAMICS     0.000 s  no       crc
";
    assert_eq!(text, expected);
}

#[test]
fn nothing_received_renders_placeholders_and_never_seen() {
    let dbc = dbc();
    let mut m = Monitor::new(&dbc).unwrap();
    m.observe(&at(Frame::standard(0x7FF, &[1]).unwrap(), T0));
    assert_eq!(m.frames_seen(), 1);
    assert!(!m.complete());
    let text = m.render(T0);
    assert!(text.starts_with("status       none received\n"), "{text}");
    assert!(
        text.contains("CRUISE_CMD                 -  no       never seen"),
        "{text}"
    );
    assert!(text.contains("faults       -\n"), "{text}");
    assert!(text.contains("\nstructure    -\n"), "{text}");
}

#[test]
fn a_structure_refusal_is_named_and_unknown_structures_are_named_by_code() {
    let dbc = dbc();
    let mut m = Monitor::new(&dbc).unwrap();
    healthy(&dbc, &mut m);
    m.observe(&at(
        status(&dbc, 1, FaultBits::STRUCTURE_REFUSED.bits(), 0.0, 0.0),
        T0 + 100 * MS,
    ));
    let text = m.render(T0 + 100 * MS);
    assert!(text.contains("\nstructure    none\n"), "{text}");
    assert!(
        text.contains("\nfaults       STRUCTURE_REFUSED\n"),
        "{text}"
    );
    assert_eq!(structure_name(1), "1-DOF");
    assert_eq!(structure_name(3), "unknown (3)");
}

#[test]
fn a_crc_bad_status_is_not_believed_and_unknown_states_are_named_by_code() {
    let dbc = dbc();
    let mut m = Monitor::new(&dbc).unwrap();
    let mut f = status(&dbc, 2, 0, 0.0, 0.0);
    f.data_mut()[2] ^= 0x01;
    m.observe(&at(f, T0));
    assert!(m.render(T0).starts_with("status       none received"));
    assert_eq!(state_name(2), "active");
    assert_eq!(state_name(7), "unknown (7)");
}

#[test]
fn a_dbc_without_the_status_message_is_refused() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc"))
        .unwrap()
        .replace("IMCD_STATUS", "OTHER_STATUS");
    let err = Monitor::new(&Dbc::parse(&text).unwrap()).err().unwrap();
    assert_eq!(err.to_string(), "the DBC has no message IMCD_STATUS");
}
