//! Codec acceptance on the bus contract dbc/imcd.dbc: round trips, refusal of out-of-range
//! values, and detection (and counting) of corrupted, repeated, mis-sized and stale frames.

use imcd::can::{
    DecodeError, EncodeError, Frame, FrameKind, MessageCodec, RxConfig, RxEvent, RxMonitor,
    SignalRole,
};
use proptest::prelude::*;

fn dbc() -> &'static imcd::can::Dbc {
    static DBC: std::sync::OnceLock<imcd::can::Dbc> = std::sync::OnceLock::new();
    DBC.get_or_init(|| {
        imcd::can::Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc"))
            .expect("imcd.dbc loads")
    })
}

/// The values a data signal may take: its DBC range (every imcd.dbc signal has one).
fn range(m: &MessageCodec, i: usize) -> (f64, f64) {
    m.signals()[i]
        .range()
        .expect("imcd.dbc gives every signal a range")
}

/// More than any message of the contract has signals (a fraction per signal).
const MAX_SIGNALS: usize = 16;

fn values_from_fractions(m: &MessageCodec, fr: &[f64]) -> Vec<f64> {
    assert!(
        m.signals().len() <= fr.len(),
        "{} has more than {} signals",
        m.name(),
        fr.len()
    );
    (0..m.signals().len())
        .map(|i| {
            let (lo, hi) = range(m, i);
            lo + fr[i] * (hi - lo)
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn every_signal_round_trips_within_its_resolution(
        msg in 0usize..5,
        fr in prop::collection::vec(0.0f64..=1.0, MAX_SIGNALS),
        counter in 0u8..16,
    ) {
        let dbc = dbc();
        let m = &dbc.messages()[msg];
        let v = values_from_fractions(m, &fr);
        let frame = m.encode(&v, counter).expect("in-range values encode");
        prop_assert_eq!(frame.len(), m.dlc());
        let mut out = vec![0.0; m.signals().len()];
        let info = m.decode(&frame, &mut out).expect("own frame decodes");
        prop_assert_eq!(info.counter, Some(counter));
        prop_assert_eq!(info.out_of_range, None);
        for (i, s) in m.signals().iter().enumerate() {
            if s.role() != SignalRole::Data {
                continue;
            }
            let err = (out[i] - v[i]).abs();
            prop_assert!(
                err <= s.factor() / 2.0 + 1e-9,
                "{}.{}: sent {} got {} (resolution {})", m.name(), s.name(), v[i], out[i], s.factor()
            );
        }
        // Decoded values are on the grid, so they encode to the identical frame.
        prop_assert_eq!(m.encode(&out, counter).expect("re-encode"), frame);
    }

    #[test]
    fn values_outside_the_dbc_range_are_refused(
        msg in 0usize..5,
        sig in 0usize..8,
        beyond in 1u32..1000,
        above in any::<bool>(),
    ) {
        let dbc = dbc();
        let m = &dbc.messages()[msg];
        let data: Vec<usize> = (0..m.signals().len())
            .filter(|&i| m.signals()[i].role() == SignalRole::Data)
            .collect();
        let sig = data[sig % data.len()];
        let s = &m.signals()[sig];
        let mut v = values_from_fractions(m, &[0.5; MAX_SIGNALS]);
        let (lo, hi) = range(m, sig);
        v[sig] = if above { hi + f64::from(beyond) * s.factor() } else { lo - f64::from(beyond) * s.factor() };
        match m.encode(&v, 0) {
            Err(EncodeError::OutOfRange { signal, .. }) => prop_assert_eq!(signal, s.name()),
            other => prop_assert!(false, "{}.{} = {}: {:?}", m.name(), s.name(), v[sig], other),
        }
    }
}

#[test]
fn edges_encode_and_one_step_beyond_does_not() {
    let dbc = dbc();
    for m in dbc.messages() {
        for (i, s) in m.signals().iter().enumerate() {
            if s.role() != SignalRole::Data {
                continue;
            }
            let (lo, hi) = range(m, i);
            let mut v = values_from_fractions(m, &[0.5; MAX_SIGNALS]);
            for edge in [lo, hi] {
                v[i] = edge;
                let f = m
                    .encode(&v, 3)
                    .unwrap_or_else(|e| panic!("{}: {e}", s.name()));
                let mut out = vec![0.0; v.len()];
                m.decode(&f, &mut out).expect("decode");
                assert!(
                    (out[i] - edge).abs() <= s.factor() / 2.0 + 1e-9,
                    "{} edge {edge}",
                    s.name()
                );
            }
            v[i] = hi + s.factor();
            let e = m.encode(&v, 3).expect_err("above max");
            assert!(
                e.to_string().starts_with(&format!("signal {}:", s.name())),
                "{e}"
            );
            v[i] = f64::NAN;
            assert!(matches!(
                m.encode(&v, 3),
                Err(EncodeError::NotFinite { .. })
            ));
        }
    }
}

#[test]
fn counter_wraps_and_is_range_checked() {
    let dbc = dbc();
    let m = dbc.message("ACTUATOR_CMD").expect("message");
    assert_eq!(m.next_counter(14), 15);
    assert_eq!(m.next_counter(15), 0);
    let v = values_from_fractions(m, &[0.0; MAX_SIGNALS]);
    assert!(matches!(
        m.encode(&v, 16),
        Err(EncodeError::CounterRange {
            counter: 16,
            max: 15,
            ..
        })
    ));
}

#[test]
fn raw_field_limits_are_refused_even_inside_the_dbc_range() {
    // A declared range wider than the field is refused at load ...
    let e = imcd::can::Dbc::parse(
        "VERSION \"\"\nNS_ :\nBS_:\nBU_: A\nBO_ 1 M: 1 A\n SG_ X : 0|8@1+ (1,0) [0|300] \"\" A\n",
    )
    .expect_err("range wider than the field");
    assert!(
        e.to_string()
            .contains("does not fit the 8-bit unsigned field"),
        "{e}"
    );
    // ... so the encoder's own field check guards signals without a range ([0|0]).
    let dbc = imcd::can::Dbc::parse(
        "VERSION \"\"\nNS_ :\nBS_:\nBU_: A\nBO_ 1 M: 1 A\n SG_ X : 0|8@1+ (1,0) [0|0] \"\" A\n",
    )
    .expect("parse");
    let m = dbc.message("M").expect("M");
    assert!(m.encode(&[255.0], 0).is_ok());
    match m.encode(&[256.0], 0) {
        Err(EncodeError::NotRepresentable { signal, hi, .. }) => {
            assert_eq!((signal.as_str(), hi), ("X", 255.0))
        }
        other => panic!("{other:?}"),
    }
}

/// The frame kind follows the DBC length: up to 8 bytes a classic data frame (the bus
/// contract's messages are all classic, and a classic node drops an FD frame), beyond 8 an FD
/// frame with bit-rate switch.
#[test]
fn encoded_frames_are_classic_up_to_8_bytes_and_fd_beyond() {
    for (len, want_fd) in [(1u8, false), (7, false), (8, false), (12, true), (64, true)] {
        let text = format!(
            "VERSION \"\"\nNS_ :\nBS_:\nBU_: A\nBO_ 1 M: {len} A\n SG_ X : 0|8@1+ (1,0) [0|255] \"\" A\n"
        );
        let dbc = imcd::can::Dbc::parse(&text).expect("parse");
        let f = dbc
            .message("M")
            .expect("M")
            .encode(&[7.0], 0)
            .expect("encode");
        assert_eq!(f.len(), usize::from(len), "length {len}");
        let kind = f.kind();
        if want_fd {
            assert!(
                matches!(
                    kind,
                    FrameKind::Fd {
                        brs: true,
                        esi: false
                    }
                ),
                "length {len}: {kind:?}"
            );
        } else {
            assert!(matches!(kind, FrameKind::Data), "length {len}: {kind:?}");
        }
    }
    for m in dbc().messages() {
        let values = values_from_fractions(m, &vec![0.0; m.signals().len()]);
        let f = m.encode(&values, 0).expect("the lower range edges encode");
        assert!(matches!(f.kind(), FrameKind::Data), "{}", m.name());
    }
}

#[test]
fn known_frame_of_the_contract() {
    // Worked by hand from the DBC layout: ACTUATOR_CMD, counter 5, ACTIVE 1, THROTTLE
    // 12.34 % (raw 1234 = 0x04D2), BRAKE 0. The CRC 0x91 is crccheck's Crc8SaeJ1850 over
    // DataID 0x1101 (01 11) followed by bytes 1..5 (15 D2 04 00 00).
    let dbc = dbc();
    let m = dbc.message("ACTUATOR_CMD").expect("message");
    let v = [0.0, 0.0, 1.0, 12.34, 0.0];
    let f = m.encode(&v, 5).expect("encode");
    assert_eq!(f.data(), &[0x91, 0x15, 0xD2, 0x04, 0x00, 0x00]);
    assert_eq!(f.id(), 0x100);
}

const MS: u64 = 1_000_000;

/// A stream of good WHEEL_SPEEDS frames through an RxMonitor, then one fault.
struct Stream {
    m: MessageCodec,
    mon: RxMonitor,
    counter: u8,
    t_ns: u64,
    out: Vec<f64>,
}

impl Stream {
    fn new() -> Self {
        let m = dbc().message("WHEEL_SPEEDS").expect("message").clone();
        let cfg = RxConfig::for_message(&m).expect("cycle time in the DBC");
        assert_eq!(cfg.cycle_time_ns, 10 * MS);
        let out = vec![0.0; m.signals().len()];
        Stream {
            m,
            mon: RxMonitor::new(cfg),
            counter: 0,
            t_ns: 0,
            out,
        }
    }
    fn frame(&mut self) -> Frame {
        let v = [0.0, 0.0, 10.0, 10.01, 9.99, 10.0];
        let f = self.m.encode(&v, self.counter).expect("encode");
        self.counter = self.m.next_counter(self.counter);
        f
    }
    fn receive(&mut self, f: &Frame) -> RxEvent {
        self.t_ns += 10 * MS;
        let outcome = self.m.decode(f, &mut self.out);
        self.mon.observe(self.t_ns, &outcome)
    }
    fn good(&mut self, n: usize) {
        for _ in 0..n {
            let f = self.frame();
            assert_eq!(self.receive(&f), RxEvent::Ok);
        }
        assert!(self.mon.is_valid());
    }
}

#[test]
fn corrupted_byte_is_detected_and_counted() {
    let mut s = Stream::new();
    s.good(5);
    let f = s.frame();
    // Every single-bit flip of every byte, the CRC byte included, fails the CRC.
    let mut detected = 0;
    for byte in 0..f.len() {
        for bit in 0..8 {
            let mut bad = f;
            bad.data_mut()[byte] ^= 1 << bit;
            let mut out = vec![0.0; s.m.signals().len()];
            assert!(matches!(
                s.m.decode(&bad, &mut out),
                Err(DecodeError::Crc { .. })
            ));
            detected += 1;
        }
    }
    assert_eq!(detected, 64);
    let mut bad = f;
    bad.data_mut()[3] ^= 0x5A;
    assert_eq!(s.receive(&bad), RxEvent::Crc);
    assert_eq!(s.mon.stats().crc_errors, 1);
    // A frame of another message with the same payload under this id fails too: data IDs.
    let other = dbc().message("VEHICLE_DYNAMICS").expect("m").clone();
    let v = [0.0, 0.0, 0.0, 10.0, 0.0, 0.0];
    let foreign = other.encode(&v, 0).expect("encode");
    let relabelled = Frame::standard(s.m.id(), foreign.data()).expect("frame");
    assert_eq!(s.receive(&relabelled), RxEvent::Crc);
    assert_eq!(s.mon.stats().crc_errors, 2);
}

#[test]
fn repeated_counter_is_detected_counted_and_a_frozen_one_invalidates() {
    let mut s = Stream::new();
    s.good(5);
    let f = s.frame();
    assert_eq!(s.receive(&f), RxEvent::Ok);
    assert_eq!(s.receive(&f), RxEvent::CounterRepeat);
    assert_eq!(s.mon.stats().counter_repeats, 1);
    assert!(s.mon.is_valid(), "one repeat is tolerated");
    assert_eq!(s.receive(&f), RxEvent::CounterRepeat);
    assert_eq!(s.receive(&f), RxEvent::CounterRepeat);
    assert_eq!(s.mon.stats().counter_repeats, 3);
    assert!(!s.mon.is_valid(), "a frozen counter invalidates the stream");
}

#[test]
fn skipped_counter_is_detected_and_counted() {
    let mut s = Stream::new();
    s.good(5);
    s.frame();
    s.frame();
    let f = s.frame();
    assert_eq!(s.receive(&f), RxEvent::CounterJump { lost: 2 });
    assert_eq!(s.mon.stats().counter_jumps, 1);
}

#[test]
fn wrong_dlc_is_detected_and_counted() {
    let mut s = Stream::new();
    s.good(5);
    let f = s.frame();
    let short = Frame::standard(f.id(), &f.data()[..7]).expect("frame");
    let mut out = vec![0.0; s.m.signals().len()];
    assert_eq!(
        s.m.decode(&short, &mut out),
        Err(DecodeError::WrongDlc {
            expected: 8,
            got: 7
        })
    );
    assert_eq!(s.receive(&short), RxEvent::Dlc);
    assert_eq!(s.mon.stats().dlc_errors, 1);
}

#[test]
fn stale_message_is_detected_and_counted() {
    let mut s = Stream::new();
    s.good(5);
    let last = s.t_ns;
    assert!(
        s.mon.tick(last + 30 * MS),
        "3 cycle times late is not yet stale"
    );
    assert!(!s.mon.tick(last + 31 * MS));
    assert!(s.mon.is_stale());
    assert_eq!(s.mon.stats().stale_events, 1);
}

#[test]
fn wrong_id_is_refused() {
    let dbc = dbc();
    let a = dbc.message("ACTUATOR_CMD").expect("m");
    let b = dbc.message("CRUISE_CMD").expect("m");
    let f = b.encode(&[0.0, 0.0, 1.0, 1.0, 20.0], 0).expect("encode");
    let mut out = vec![0.0; a.signals().len()];
    assert_eq!(
        a.decode(&f, &mut out),
        Err(DecodeError::WrongId {
            expected: 0x100,
            got: 0x110
        })
    );
}

#[test]
fn named_api_round_trips() {
    let dbc = dbc();
    let f = dbc
        .encode_named(
            "CRUISE_CMD",
            &[("REQUEST", 1.0), ("STRUCTURE", 1.0), ("SET_SPEED", 27.78)],
            9,
        )
        .expect("encode");
    let (name, values) = dbc.decode_named(&f).expect("decode");
    assert_eq!(name, "CRUISE_CMD");
    let get = |n: &str| values.iter().find(|(k, _)| *k == n).map(|(_, v)| *v);
    assert_eq!(get("COUNTER"), Some(9.0));
    assert_eq!(get("REQUEST"), Some(1.0));
    assert!((get("SET_SPEED").expect("set speed") - 27.78).abs() < 0.005);
    let e = dbc
        .encode_named("CRUISE_CMD", &[("REQUEST", 1.0), ("STRUCTURE", 1.0)], 0)
        .expect_err("missing");
    assert_eq!(
        e.to_string(),
        "message CRUISE_CMD: no value given for signal SET_SPEED"
    );
    let e = dbc
        .encode_named("CRUISE_CMD", &[("NOPE", 1.0)], 0)
        .expect_err("unknown");
    assert_eq!(e.to_string(), "message CRUISE_CMD has no signal NOPE");
}

#[test]
fn multiplexed_fixture_decodes_only_the_selected_page() {
    let dbc = mux_fixture();
    let m = dbc.message("MUXED").expect("m");
    let f = mux_page1(&dbc);
    let (_, vals) = dbc.decode_named(&f).expect("decode");
    let names: Vec<&str> = vals.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, ["MUX", "COMMON", "A1", "B1", "F1"]);
    let mut out = vec![0.0; m.signals().len()];
    m.decode(&f, &mut out).expect("decode");
    let a0 = m.signal_index("A0").expect("A0");
    assert!(out[a0].is_nan(), "page-0 signal absent from a page-1 frame");
    assert_eq!(out[m.signal_index("A1").expect("A1")], -2.25);
    assert_eq!(out[m.signal_index("F1").expect("F1")], 1.5);
}

// A float signal that carries NaN or an infinity says nothing about the vehicle: the frame is
// out of range even when the DBC declares no range ([0|0]), so the control loop never takes
// it as a good value (validity judges out-of-range frames invalid).
#[test]
fn a_float_signal_carrying_nan_or_infinity_is_out_of_range() {
    let dbc = mux_fixture();
    let m = dbc.message("MUXED").expect("m");
    let f1 = m.signal_index("F1").expect("F1");
    assert_eq!(
        m.signals()[f1].range(),
        None,
        "the fixture's F1 declares no range"
    );
    let good = mux_page1(&dbc);
    let mut out = vec![0.0; m.signals().len()];
    assert_eq!(m.unpack(&good, &mut out).unwrap().out_of_range, None);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut f = good;
        // F1 is 32|32@1-: bytes 4..8, little-endian.
        f.data_mut()[4..8].copy_from_slice(&bad.to_bits().to_le_bytes());
        let info = m.unpack(&f, &mut out).unwrap();
        assert_eq!(info.out_of_range, Some(f1), "{bad}");
    }
}

/// The multiplexed fixture DBC (Motorola signals, a float, pages 0-2).
fn mux_fixture() -> imcd::can::Dbc {
    imcd::can::Dbc::from_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/dbc/motorola_mux.dbc"
    ))
    .expect("fixture")
}

/// A page-1 MUXED frame of the fixture: COMMON 7, A1 -2.25, B1 9, F1 1.5.
fn mux_page1(dbc: &imcd::can::Dbc) -> imcd::can::Frame {
    dbc.encode_named(
        "MUXED",
        &[
            ("MUX", 1.0),
            ("COMMON", 7.0),
            ("A1", -2.25),
            ("B1", 9.0),
            ("F1", 1.5),
        ],
        0,
    )
    .expect("encode page 1")
}
