//! DBC-encoded frames sent by the transport, captured by `candump -L`, read back with the
//! candump log reader and decoded: the values are the ones encoded, and the CRC byte candump
//! saw is right by an independent CRC-8/SAE-J1850.

use std::time::Duration;

use imcd::can::bus::Bus;
use imcd::can::{Dbc, Frame, LogReader, RxFilter};

use crate::support::{open, send, serial, Candump};

/// CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, not reflected), bit by bit.
fn crc8_j1850(bytes: &[u8]) -> u8 {
    let mut crc = 0xFFu8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x1D
            } else {
                crc << 1
            };
        }
    }
    crc ^ 0xFF
}

#[test]
fn crc_reference_matches_the_published_check_value() {
    // The catalogue check value of CRC-8/SAE-J1850 over "123456789".
    assert_eq!(crc8_j1850(b"123456789"), 0x4B);
}

/// (message, signal values, counter).
type Sent = (&'static str, Vec<(&'static str, f64)>, u8);

#[test]
fn dbc_frames_seen_by_candump_decode_to_the_values_sent() {
    let _g = serial();
    let dbc = Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc"))
        .unwrap_or_else(|e| panic!("dbc/imcd.dbc: {e}"));
    // Values on each signal's scaling grid, so they must come back exactly.
    let sent: Vec<Sent> = vec![
        (
            "ACTUATOR_CMD",
            vec![("ACTIVE", 1.0), ("THROTTLE_PCT", 37.25), ("BRAKE_PCT", 0.0)],
            0,
        ),
        (
            "ACTUATOR_CMD",
            vec![("ACTIVE", 1.0), ("THROTTLE_PCT", 0.0), ("BRAKE_PCT", 99.99)],
            15,
        ),
        (
            "IMCD_STATUS",
            vec![
                ("STATE", 2.0),
                ("ACTIVE_STRUCTURE", 1.0),
                ("FAULT_BITS", 261.0),
                ("LOOP_OVERRUNS", 7.0),
                ("SPEED_ERROR", -1.24),
                ("LOOP_LATENESS_US", 350.0),
                ("TRACTION_REDUCTION_PCT", 12.0),
            ],
            9,
        ),
    ];
    let (tx, _rx) = open("vcan0", RxFilter::All).split();
    let dump = Candump::start("vcan0");
    dump.sync(&tx, &Frame::standard(0x7FE, &[0xAA]).unwrap());
    let mut frames = Vec::new();
    for (msg, values, counter) in &sent {
        let f = dbc
            .encode_named(msg, values, *counter)
            .unwrap_or_else(|e| panic!("encode {msg}: {e}"));
        send(&tx, &f);
        frames.push(f);
    }
    let mut log = String::new();
    for _ in &sent {
        log.push_str(
            &dump
                .next_line(Duration::from_secs(5))
                .expect("candump line"),
        );
        log.push('\n');
    }
    let records: Vec<_> = LogReader::new(log.as_bytes())
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("candump output does not parse: {e}\n{log}"));
    assert_eq!(records.len(), sent.len());

    for ((rec, (msg, values, counter)), f) in records.iter().zip(&sent).zip(&frames) {
        assert_eq!(rec.iface, "vcan0");
        assert_eq!(
            &rec.frame, f,
            "bytes on the bus differ from the encoded frame"
        );
        let codec = dbc.message(msg).expect("message");
        let d = rec.frame.data();
        let did = codec.data_id().unwrap_or(0);
        let mut body = vec![(did & 0xFF) as u8, (did >> 8) as u8];
        body.extend_from_slice(&d[1..]);
        assert_eq!(d[0], crc8_j1850(&body), "{msg}: CRC byte");
        let (name, decoded) = dbc
            .decode_named(&rec.frame)
            .unwrap_or_else(|e| panic!("decode {msg}: {e}"));
        assert_eq!(name, *msg);
        let get = |s: &str| {
            decoded
                .iter()
                .find(|(n, _)| *n == s)
                .map(|&(_, v)| v)
                .unwrap_or_else(|| panic!("{msg}: no {s} in {decoded:?}"))
        };
        for &(sig, want) in values {
            let got = get(sig);
            assert!(
                (got - want).abs() < 1e-9,
                "{msg}.{sig}: sent {want}, decoded {got}"
            );
        }
        assert_eq!(get("COUNTER"), f64::from(*counter), "{msg}: counter");
    }
}
