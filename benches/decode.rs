//! Decoding a one-hour candump log of the imcd bus end to end.
//!
//! Generates the log (`support/hour_log.rs`) into a temporary file (WHEEL_SPEEDS, VEHICLE_DYNAMICS and ACTUATOR_CMD at
//! 100 Hz, CRUISE_CMD and IMCD_STATUS at 10 Hz, 1 152 000 frames), then times:
//!
//! 1. read + parse + decode + receive checks: `LogReader` over a `BufReader`, identifier
//!    lookup, `MessageCodec::decode`, `RxMonitor::observe`;
//! 2. the same through `decode_log_csv` into a sink (what `imcctl decode` does, CSV
//!    formatting included);
//! 3. `decode` and `encode` alone on frames in memory (ns per frame).
//!
//! Prints frames/s, seconds per hour of log, and the process's peak resident memory (VmHWM).
//! Run: `cargo bench --bench decode`. Figures, never assertions.

use std::fs::File;
use std::io::{self, BufReader, BufWriter};
use std::time::Instant;

use imcd::can::{decode_log_csv, Dbc, Frame, LogReader, RxConfig, RxMonitor};

#[path = "support/hour_log.rs"]
mod hour_log;
use hour_log::{generate, values};

const HOUR_S: u64 = 3600;
const RUNS: usize = 3;

fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn decode_checked(dbc: &Dbc, path: &std::path::Path) -> (u64, u64) {
    let reader = LogReader::new(BufReader::with_capacity(
        1 << 16,
        File::open(path).expect("open log"),
    ));
    let mut monitors: Vec<RxMonitor> = dbc
        .messages()
        .iter()
        .map(|m| RxMonitor::new(RxConfig::for_message(m).expect("cycle time")))
        .collect();
    let mut out = [0.0f64; 16];
    let (mut frames, mut ok) = (0u64, 0u64);
    for rec in reader {
        let rec = rec.expect("well-formed log");
        frames += 1;
        let Some(mi) = dbc.message_index(rec.frame.id(), rec.frame.is_extended()) else {
            continue;
        };
        let m = &dbc.messages()[mi];
        let outcome = m.decode(&rec.frame, &mut out[..m.signals().len()]);
        if monitors[mi].observe(rec.t_ns, &outcome) == imcd::can::RxEvent::Ok {
            ok += 1;
        }
    }
    (frames, ok)
}

fn main() {
    let dbc = Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).expect("dbc");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("hour.log");
    let t = Instant::now();
    let frames = generate(&dbc, &path, HOUR_S).expect("generate log");
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    println!(
        "generated 1 h log: {frames} frames, {:.1} MiB, in {:.2} s",
        size as f64 / (1 << 20) as f64,
        t.elapsed().as_secs_f64()
    );

    let mut best = f64::INFINITY;
    for run in 1..=RUNS {
        let t = Instant::now();
        let (n, ok) = decode_checked(&dbc, &path);
        let s = t.elapsed().as_secs_f64();
        best = best.min(s);
        assert_eq!(n, frames);
        println!(
            "read+parse+decode+check run {run}: {s:.3} s for 1 h of log, {:.0} frames/s, {ok} ok",
            n as f64 / s
        );
    }
    println!(
        "read+parse+decode+check best: {best:.3} s per hour of log, {:.0} frames/s",
        frames as f64 / best
    );

    let mut best = f64::INFINITY;
    for run in 1..=RUNS {
        let t = Instant::now();
        let file = BufReader::with_capacity(1 << 16, File::open(&path).expect("open"));
        let mut sink = BufWriter::with_capacity(1 << 16, io::sink());
        let summary = decode_log_csv(&dbc, file, &mut sink).expect("decode");
        let s = t.elapsed().as_secs_f64();
        best = best.min(s);
        assert_eq!(summary.rows, frames);
        println!(
            "decode to CSV (imcctl decode) run {run}: {s:.3} s, {:.0} frames/s",
            frames as f64 / s
        );
    }
    println!(
        "decode to CSV best: {best:.3} s per hour of log, {:.0} frames/s",
        frames as f64 / best
    );

    // The codec alone, on frames in memory.
    let ws = dbc.message("WHEEL_SPEEDS").expect("message");
    let wi = dbc
        .messages()
        .iter()
        .position(|m| m.name() == "WHEEL_SPEEDS")
        .expect("index");
    let v = values(&dbc, wi, 1.0);
    let n = 2_000_000u32;
    let t = Instant::now();
    let mut last = Frame::standard(0, &[]).expect("frame");
    for i in 0..n {
        last = ws
            .encode(std::hint::black_box(&v), (i % 16) as u8)
            .expect("encode");
    }
    let enc_ns = t.elapsed().as_nanos() as f64 / f64::from(n);
    let mut out = vec![0.0; ws.signals().len()];
    let t = Instant::now();
    let mut sum = 0.0;
    for _ in 0..n {
        ws.decode(std::hint::black_box(&last), &mut out)
            .expect("decode");
        sum += out[2];
    }
    let dec_ns = t.elapsed().as_nanos() as f64 / f64::from(n);
    std::hint::black_box(sum);
    println!("WHEEL_SPEEDS encode: {enc_ns:.1} ns/frame, decode (with CRC): {dec_ns:.1} ns/frame");
    match peak_rss_kib() {
        Some(k) => println!("peak resident memory (VmHWM): {:.1} MiB", k as f64 / 1024.0),
        None => println!("peak resident memory: not available (/proc/self/status)"),
    }
}
