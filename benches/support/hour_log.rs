//! The generated candump log of the imcd bus that `benches/decode.rs` and the offline part of
//! `scripts/bench` (`examples/bench_offline_log.rs`) decode: WHEEL_SPEEDS, VEHICLE_DYNAMICS and
//! ACTUATOR_CMD at 100 Hz, CRUISE_CMD and IMCD_STATUS at 10 Hz, smooth in-range signals with
//! counters and CRCs, 320 frames a second of log (1 152 000 an hour). Included by `#[path]`.

use std::fs::File;
use std::io::{self, BufWriter};

use imcd::can::{Dbc, LogWriter};

/// Values for message `mi` at time `t` (s): smooth signals inside each DBC range.
pub fn values(dbc: &Dbc, mi: usize, t: f64) -> Vec<f64> {
    let m = &dbc.messages()[mi];
    m.signals()
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (lo, hi) = s.range().unwrap_or((0.0, 0.0));
            let phase = (t * 0.05 + i as f64).sin() * 0.5 + 0.5;
            lo + phase * (hi - lo)
        })
        .collect()
}

/// Writes `seconds` of log to `path`; returns the number of frames.
pub fn generate(dbc: &Dbc, path: &std::path::Path, seconds: u64) -> io::Result<u64> {
    let mut w = LogWriter::new(BufWriter::with_capacity(1 << 16, File::create(path)?));
    let names = [
        "WHEEL_SPEEDS",
        "VEHICLE_DYNAMICS",
        "ACTUATOR_CMD",
        "CRUISE_CMD",
        "IMCD_STATUS",
    ];
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            dbc.messages()
                .iter()
                .position(|m| m.name() == *n)
                .expect("message in imcd.dbc")
        })
        .collect();
    let mut counters = [0u8; 5];
    let t0_ns: u64 = 1_700_000_000_000_000_000;
    let mut frames = 0;
    for tick in 0..seconds * 100 {
        let t_ns = t0_ns + tick * 10_000_000;
        for (k, &mi) in idx.iter().enumerate() {
            let every = if k < 3 { 1 } else { 10 };
            if tick % every != 0 {
                continue;
            }
            let m = &dbc.messages()[mi];
            let v = values(dbc, mi, tick as f64 / 100.0);
            let f = m.encode(&v, counters[k]).expect("in-range values");
            counters[k] = m.next_counter(counters[k]);
            w.write_frame(t_ns + k as u64 * 100_000, "vcan0", &f)?;
            frames += 1;
        }
    }
    w.flush()?;
    Ok(frames)
}
