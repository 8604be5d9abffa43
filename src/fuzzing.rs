//! The bodies of the cargo-fuzz targets (`fuzz/fuzz_targets/*.rs`), kept here so the stable
//! host test `tests/fuzz_regressions.rs` replays every saved input through the same code.
//! Not an API: each function takes arbitrary bytes and panics only when a property fails.
//!
//! Beyond "no panic", the properties checked are:
//!
//! - every error displays as one non-empty line;
//! - `dbc`: every message of a DBC that loads decodes any payload of its length, and what
//!   decodes with finite, in-range values re-encodes to the same carried bits;
//! - `frame_decode` (the bus contract and the Motorola/multiplexed fixture): `decode` and
//!   `unpack` agree; a frame that decodes with in-range values re-encodes to the same payload
//!   bits and decodes again to the same values; the receive monitor's counts add up to the
//!   frames it judged, its bucket stays within its cap, and it is never valid while stale;
//! - `candump`: every record read, written back (9-digit timestamps), reads back equal;
//! - `config`: the effective configuration printed by `--check-config` loads back equal;
//! - `scenario`: a scenario that loads builds an emulator node that runs its first steps.
//!
//! Sits at the top with `offline`: it reaches into `can`, `daemon` and `plant`, nothing
//! imports it.

use std::path::Path;
use std::sync::OnceLock;

use crate::can::candump::{format_record, parse_line, Line, TimestampPrecision};
use crate::can::crc::frame_crc;
use crate::can::signal::{SignalRole, ValueKind};
use crate::can::{
    Dbc, DecodeError, DecodeInfo, Frame, LogReader, MessageCodec, RxConfig, RxEvent, RxMonitor,
};

/// A target's body: arbitrary bytes in, a panic when a property fails.
pub type Target = fn(&[u8]);

/// The targets by name: the fuzz crate's binaries and the `tests/fixtures/fuzz/<name>/`
/// folders use these names.
pub const TARGETS: &[(&str, Target)] = &[
    ("dbc", dbc),
    ("frame_decode", frame_decode),
    ("candump", candump),
    ("config", config),
    ("scenario", scenario),
];

fn one_line(what: &str, e: &dyn std::fmt::Display) {
    let s = e.to_string();
    assert!(!s.trim().is_empty(), "{what}: empty error message");
    assert!(
        !s.contains('\n'),
        "{what}: error on more than one line: {s:?}"
    );
}

fn contract() -> &'static Dbc {
    static DBC: OnceLock<Dbc> = OnceLock::new();
    DBC.get_or_init(|| Dbc::parse(include_str!("../dbc/imcd.dbc")).expect("dbc/imcd.dbc"))
}

fn fixed_dbcs() -> &'static [Dbc; 2] {
    static DBCS: OnceLock<[Dbc; 2]> = OnceLock::new();
    DBCS.get_or_init(|| {
        let moto = include_str!("../tests/fixtures/dbc/motorola_mux.dbc");
        [
            contract().clone(),
            Dbc::parse(moto).expect("motorola_mux.dbc"),
        ]
    })
}

/// Bit-for-bit equality, so NaN == NaN.
fn same(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Equal as numbers, or both NaN: a float field holding -0.0 decodes as 0.0 (the offset is
/// added), which encodes as +0.0, so float bits are compared as values.
fn same_value(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x == y || x.is_nan() && y.is_nan())
}

/// The payload bits the frame described by `info` carries (selected multiplexed signals,
/// plain signals, switch, counter and CRC), byte by byte: those of the float signals when
/// `floats`, of the others when not.
fn carried_mask(m: &MessageCodec, info: &DecodeInfo, floats: bool) -> [u8; 64] {
    let mut mask = [0u8; 64];
    for (i, s) in m.signals().iter().enumerate() {
        let float = matches!(s.kind, ValueKind::Float32 | ValueKind::Float64);
        if !m.carries(i, info) || float != floats {
            continue;
        }
        let occ = s.layout.occupancy(s.size, s.byte_order);
        for (byte, m) in mask.iter_mut().enumerate() {
            *m |= (occ[byte / 8] >> (8 * (byte % 8))) as u8;
        }
    }
    mask
}

/// Decodes `frame` as `m`; when it decodes with finite in-range values, re-encodes it and
/// checks the carried bits and the values come back. `exact` is false for DBCs from the
/// fuzzer, whose scaling can lose bits in f64 (a factor of 1e-300, a 64-bit raw field): there
/// only a second round trip must be stable.
fn round_trip(m: &MessageCodec, frame: &Frame, exact: bool) {
    let n = m.signals().len();
    let mut out = vec![0.0; n];
    let mut unpacked = vec![0.0; n];
    let decoded = m.decode(frame, &mut out);
    let info = match m.unpack(frame, &mut unpacked) {
        Ok(info) => info,
        Err(e) => {
            one_line("unpack error", &e);
            assert_eq!(decoded, Err(e), "decode and unpack disagree");
            return;
        }
    };
    match (&decoded, info.crc_mismatch) {
        (Err(DecodeError::Crc { expected, got }), Some(c)) => {
            assert_eq!((c.expected, c.got), (*expected, *got));
            return;
        }
        (Ok(d), None) => {
            assert_eq!(*d, info, "decode and unpack disagree");
            assert!(same(&out, &unpacked), "decode and unpack values differ");
        }
        other => panic!("decode and unpack disagree: {other:?}"),
    }
    // A float signal without a DBC range may carry NaN: the encoder refuses it.
    let data_values_ok = m
        .signals()
        .iter()
        .zip(&out)
        .enumerate()
        .all(|(i, (s, v))| s.role != SignalRole::Data || !m.carries(i, &info) || v.is_finite());
    if info.out_of_range.is_some() || !data_values_ok {
        return;
    }
    let counter = info.counter.unwrap_or(0);
    let again = match m.encode(&out, counter) {
        Ok(f) => f,
        Err(e) => {
            one_line("encode error", &e);
            assert!(
                !exact,
                "{}: decoded {out:?} does not re-encode: {e}",
                m.name()
            );
            return;
        }
    };
    let mask = carried_mask(m, &info, false);
    let float_mask = carried_mask(m, &info, true);
    if exact {
        // The bits no signal carries come back as 0, and the CRC, which covers them, is
        // computed again over what is left. Float fields are compared as values (below).
        let mut expected = [0u8; 64];
        for (i, (e, a)) in expected.iter_mut().zip(frame.data()).enumerate() {
            let b = again.data().get(i).copied().unwrap_or(0);
            *e = (a & mask[i]) | (b & float_mask[i]);
        }
        let expected = &mut expected[..frame.len()];
        if let Some(c) = m.crc_index() {
            let crc = frame_crc(m.data_id().unwrap_or(0), expected, m.crc_byte);
            m.signals()[c].insert(expected, u64::from(crc));
        }
        assert_eq!(again.len(), frame.len(), "{}: length", m.name());
        for (i, (a, b)) in expected.iter().zip(again.data()).enumerate() {
            assert_eq!(
                *a,
                *b,
                "{}: byte {i} re-encodes differently ({:02x?} -> {:02x?})",
                m.name(),
                frame.data(),
                again.data()
            );
        }
    }
    let mut back = vec![0.0; n];
    let info2 = m
        .decode(&again, &mut back)
        .expect("a re-encoded frame decodes");
    assert_eq!(info2.counter, info.counter);
    if let Some(c) = m.crc_index() {
        // The CRC was computed again (above); every other value must come back.
        back[c] = out[c];
    }
    if exact {
        assert!(
            same_value(&back, &out),
            "{}: {out:?} decodes back as {back:?}",
            m.name()
        );
    } else if let Ok(third) = m.encode(&back, counter) {
        assert_eq!(
            third.data(),
            again.data(),
            "{}: a second round trip moves",
            m.name()
        );
    }
}

/// `fuzz_targets/dbc.rs`: a DBC file's bytes, loaded as [`Dbc::from_file`] reads them.
pub fn dbc(data: &[u8]) {
    let dbc = match Dbc::from_bytes(data) {
        Ok(d) => d,
        Err(e) => return one_line("DBC error", &e),
    };
    for (i, m) in dbc.messages().iter().enumerate() {
        assert_eq!(dbc.message_index(m.id(), m.is_extended()), Some(i));
        // Payload patterns: zeros, ones, and the input's own bytes.
        let len = m.dlc();
        let mut own = [0u8; 64];
        for (j, b) in own.iter_mut().enumerate().take(len) {
            *b = data
                .get(j.wrapping_mul(7) % data.len().max(1))
                .copied()
                .unwrap_or(0);
        }
        for payload in [[0u8; 64], [0xffu8; 64], own] {
            let frame = if len > 8 {
                Frame::fd(m.id(), m.is_extended(), &payload[..len], true, false)
            } else {
                Frame::new(m.id(), m.is_extended(), &payload[..len])
            }
            .expect("the DBC checked id and length at load");
            round_trip(m, &frame, false);
            let _ = dbc.decode_named(&frame);
        }
    }
}

/// Reads input bytes as a sequence of fields.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> Option<u8> {
        let (&b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(b)
    }
    fn take(&mut self, n: usize) -> &[u8] {
        let (a, b) = self.0.split_at(n.min(self.0.len()));
        self.0 = b;
        a
    }
}

/// `fuzz_targets/frame_decode.rs`: a stream of received frames for the bus contract (first
/// byte even) or the Motorola/multiplexed fixture (odd), each decoded and fed to its
/// message's receive monitor. Per frame: message selector, time step (ms), flags, length,
/// payload. Flags: bit 0 fix the CRC, bit 1 set the counter to the next one, bit 2 remote,
/// bit 3 FD, bit 4 extended id, bit 5 another message's id.
pub fn frame_decode(data: &[u8]) {
    let mut input = Bytes(data);
    let Some(which) = input.u8() else { return };
    let dbc = &fixed_dbcs()[usize::from(which & 1)];
    let msgs = dbc.messages();
    let mut monitors: Vec<RxMonitor> = msgs
        .iter()
        .map(|m| {
            RxMonitor::new(
                RxConfig::for_message(m)
                    .unwrap_or_else(|| RxConfig::new(10_000_000, m.counter_modulus().unwrap_or(0))),
            )
        })
        .collect();
    let mut judged = vec![0u64; msgs.len()];
    let mut counters = vec![0u8; msgs.len()];
    let mut t_ns = 0u64;
    while let (Some(sel), Some(dt), Some(flags), Some(len)) =
        (input.u8(), input.u8(), input.u8(), input.u8())
    {
        let k = usize::from(sel) % msgs.len();
        let m = &msgs[k];
        t_ns += u64::from(dt) * 1_000_000;
        let len = usize::from(len) % 65;
        let mut payload = [0u8; 64];
        let given = input.take(len);
        payload[..given.len()].copy_from_slice(given);
        let payload = &mut payload[..len];
        if flags & 2 != 0 && len >= m.dlc() {
            if let Some(c) = m.counter_index() {
                counters[k] = m.next_counter(counters[k]);
                m.signals()[c].insert(payload, u64::from(counters[k]));
            }
        }
        if flags & 1 != 0 && len >= m.dlc() {
            if let Some(c) = m.crc_index() {
                let crc = frame_crc(m.data_id().unwrap_or(0), &payload[..m.dlc()], m.crc_byte);
                m.signals()[c].insert(payload, u64::from(crc));
            }
        }
        let id = if flags & 32 != 0 {
            msgs[usize::from(sel / 8) % msgs.len()].id()
        } else {
            m.id()
        };
        let extended = m.is_extended() ^ (flags & 16 != 0);
        let frame = if flags & 4 != 0 {
            Frame::remote(id, extended, len as u8)
        } else if flags & 8 != 0 {
            Frame::fd(id, extended, payload, flags & 64 != 0, flags & 128 != 0)
        } else {
            Frame::new(id, extended, payload)
        };
        let Ok(frame) = frame else { continue };

        round_trip(m, &frame, true);
        if let Err(e) = dbc.decode_named(&frame) {
            one_line("decode_named error", &e);
        }
        let mut out = vec![0.0; m.signals().len()];
        let outcome = m.decode(&frame, &mut out);
        let mon = &mut monitors[k];
        let event = mon.observe(t_ns, &outcome);
        if event != RxEvent::Ignored {
            judged[k] += 1;
        }
        if event == RxEvent::Ok {
            assert!(outcome.is_ok(), "{event:?} for {outcome:?}");
        }
        let s = mon.stats();
        let counted = s.frames_ok
            + s.crc_errors
            + s.dlc_errors
            + s.range_errors
            + s.counter_repeats
            + s.counter_jumps;
        assert_eq!(counted, judged[k], "{}: counts {s:?}", m.name());
        assert!(mon.bucket() <= mon.config().bucket_cap);
        assert!(!(mon.is_valid() && mon.is_stale()), "valid while stale");
        assert!(
            !mon.is_valid() || s.frames_ok > 0,
            "valid before any good frame"
        );
        for other in monitors.iter_mut() {
            let valid = other.tick(t_ns);
            assert!(!(valid && other.is_stale()));
        }
    }
}

/// `fuzz_targets/candump.rs`: a candump log, read line by line, each record written back and
/// read again; the same log through `imcctl decode`'s CSV with the bus contract.
pub fn candump(data: &[u8]) {
    let lines = data.split(|b| *b == b'\n').count() as u64;
    for r in LogReader::new(data) {
        let rec = match r {
            Ok(rec) => rec,
            Err(e) => {
                one_line("log error", &e);
                assert!(
                    (1..=lines).contains(&e.line()),
                    "line {} of {lines}",
                    e.line()
                );
                continue;
            }
        };
        let mut buf = [0u8; 256];
        let Ok(n) = format_record(&rec, TimestampPrecision::Nanos, &mut buf) else {
            // The writer refuses interface names it cannot write back (spaces, > 64 bytes).
            continue;
        };
        match parse_line(&buf[..n]) {
            Ok(Line::Record(back)) => assert_eq!(
                back,
                rec,
                "written as {:?}",
                String::from_utf8_lossy(&buf[..n])
            ),
            other => panic!(
                "{rec:?} written as {:?} reads back as {other:?}",
                String::from_utf8_lossy(&buf[..n])
            ),
        }
    }
    if let Err(e) = crate::can::decode_log_csv(contract(), data, &mut std::io::sink()) {
        one_line("decode_log_csv error", &e);
    }
}

/// `fuzz_targets/config.rs`: the daemon's config file, then (after a NUL byte) environment
/// variables, one `NAME=VALUE` a line (`IMCD_` is prefixed when missing).
pub fn config(data: &[u8]) {
    use crate::daemon::config::{load_text, Overrides};
    let (file, env) = match data.iter().position(|b| *b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let Ok(text) = std::str::from_utf8(file) else {
        return; // read_to_string refuses it (tests/bad_files.rs)
    };
    let env: Vec<(String, String)> = String::from_utf8_lossy(env)
        .lines()
        .filter_map(|l| {
            let (k, v) = l.split_once('=')?;
            let k = if k.to_ascii_uppercase().starts_with("IMCD_") {
                k.to_string()
            } else {
                format!("IMCD_{k}")
            };
            Some((k, v.to_string()))
        })
        .collect();
    let path = Path::new("fuzz.toml");
    let cfg = match load_text(text, path, env, &Overrides::default()) {
        Ok(c) => c,
        Err(e) => return one_line("config error", &e),
    };
    let printed = cfg.to_toml();
    let again = load_text(&printed, path, Vec::new(), &Overrides::default())
        .unwrap_or_else(|e| panic!("the effective config does not load: {e}\n{printed}"));
    assert_eq!(
        again, cfg,
        "the effective config loads differently:\n{printed}"
    );
}

/// `fuzz_targets/scenario.rs`: a scenario file; one that loads must build an emulator node on
/// the bus contract and run its first output steps.
pub fn scenario(data: &[u8]) {
    use crate::plant::{node::NodeOutput, PlantNode, Scenario};
    let Ok(text) = std::str::from_utf8(data) else {
        return; // read_to_string refuses it (tests/bad_files.rs)
    };
    let s = match Scenario::parse(text, "fuzz.toml") {
        Ok(s) => s,
        Err(e) => return one_line("scenario error", &e),
    };
    let mut node = match PlantNode::new(&s, contract()) {
        Ok(n) => n,
        Err(e) => return one_line("plant error", &e),
    };
    let mut out = NodeOutput::default();
    for _ in 0..20 {
        if node.is_finished() {
            break;
        }
        let t = node.next_deadline_ns();
        node.poll(t, &mut out);
    }
}
