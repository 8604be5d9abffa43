//! `imcctl decode` end to end: the built binary on fixture logs whose frames python-cantools
//! encoded (tests/fixtures/logs/make_imcd_sample.py), with the project's dbc/imcd.dbc.

use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run(log: &str) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .current_dir(ROOT)
        .args(["decode", log])
        .output()
        .expect("imcctl runs");
    (
        out.status.success(),
        String::from_utf8(out.stdout).expect("utf8"),
        String::from_utf8(out.stderr).expect("utf8"),
    )
}

/// The cells of one CSV row as (column name, value) for the non-empty ones.
fn cells<'a>(header: &'a str, row: &'a str) -> Vec<(&'a str, &'a str)> {
    header
        .split(',')
        .zip(row.split(','))
        .filter(|(_, v)| !v.is_empty())
        .collect()
}

#[test]
fn decodes_the_sample_log_with_the_default_dbc() {
    let (ok, out, err) = run("tests/fixtures/logs/imcd_sample.log");
    assert!(ok, "exit status, stderr: {err}");
    let lines: Vec<&str> = out.lines().collect();
    let header = lines[0];
    let cols: Vec<&str> = header.split(',').collect();
    assert_eq!(cols[..3], ["t", "message", "ACTUATOR_CMD.CRC"]);
    assert_eq!(cols.last(), Some(&"check"));
    assert_eq!(cols.len(), 2 + 31 + 1, "one column per signal of the DBC");
    assert_eq!(lines.len(), 1 + 12, "12 frames of known ids");
    for row in &lines[1..] {
        assert_eq!(row.split(',').count(), cols.len(), "{row}");
    }
    let row = |i: usize| cells(header, lines[i]);
    assert_eq!(
        row(1),
        [
            ("t", "1700000000.000000"),
            ("message", "WHEEL_SPEEDS"),
            ("WHEEL_SPEEDS.CRC", "79"),
            ("WHEEL_SPEEDS.COUNTER", "0"),
            ("WHEEL_SPEEDS.WHEEL_SPEED_FL", "10.00"),
            ("WHEEL_SPEEDS.WHEEL_SPEED_FR", "10.01"),
            ("WHEEL_SPEEDS.WHEEL_SPEED_RL", "9.99"),
            ("WHEEL_SPEEDS.WHEEL_SPEED_RR", "10.00"),
            ("check", "ok"),
        ]
    );
    let r2 = row(2);
    assert!(
        r2.contains(&("VEHICLE_DYNAMICS.SLIP_RATIO", "-0.125")),
        "{r2:?}"
    );
    assert!(
        r2.contains(&("VEHICLE_DYNAMICS.LONG_ACCEL", "1.50")),
        "{r2:?}"
    );
    assert!(row(3).contains(&("ACTUATOR_CMD.THROTTLE_PCT", "12.34")));
    assert!(row(4).contains(&("CRUISE_CMD.SET_SPEED", "27.78")));
    assert!(
        row(4).contains(&("CRUISE_CMD.STRUCTURE", "1")),
        "numbers, not value names"
    );
    let r5 = row(5);
    for want in [
        ("IMCD_STATUS.STATE", "2"),
        ("IMCD_STATUS.ACTIVE_STRUCTURE", "2"),
        ("IMCD_STATUS.FAULT_BITS", "4129"),
        ("IMCD_STATUS.SPEED_ERROR", "-0.50"),
        ("IMCD_STATUS.LOOP_LATENESS_US", "150"),
        ("IMCD_STATUS.TRACTION_REDUCTION_PCT", "25"),
    ] {
        assert!(r5.contains(&want), "{want:?} in {r5:?}");
    }
    let checks: Vec<&str> = lines[1..]
        .iter()
        .map(|l| l.rsplit(',').next().expect("check"))
        .collect();
    assert_eq!(
        checks,
        [
            "ok",
            "ok",
            "ok",
            "ok",
            "ok",
            "ok",
            "counter-repeat",
            "counter-jump",
            "crc",
            "dlc",
            "ok",
            "remote"
        ]
    );
    // The CRC-failed frame still shows its (corrupted) values; the wrong-length one none.
    assert!(row(9).contains(&("WHEEL_SPEEDS.WHEEL_SPEED_RR", "4.88")));
    assert_eq!(row(10).len(), 3, "t, message and check only: {:?}", row(10));
    assert!(row(11).contains(&("t", "1700000000.044000123")));
    assert!(
        err.contains("1 frames with unknown ids") && err.contains("7AB x1"),
        "{err}"
    );
    assert!(err.contains("1 error frames"), "{err}");
}

#[test]
fn malformed_line_is_a_one_line_error_after_the_printed_rows() {
    let (ok, out, err) = run("tests/fixtures/logs/malformed.log");
    assert!(!ok, "non-zero exit");
    assert_eq!(
        out.lines().count(),
        3,
        "header and the two rows before line 3:\n{out}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("malformed.log: line 3: bad frame `100#0`"),
        "{err}"
    );
}

#[test]
fn missing_dbc_is_a_one_line_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .current_dir(ROOT)
        .args([
            "decode",
            "tests/fixtures/logs/imcd_sample.log",
            "--dbc",
            "nope.dbc",
        ])
        .output()
        .expect("imcctl runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("nope.dbc"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn any_dbc_works_the_fixture_with_motorola_and_multiplexing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("mux.log");
    // MUXED page 1: MUX=1, COMMON=7, A1 raw -29 (= -2.25), B1=9, F1=1.5f32.
    std::fs::write(
        &log,
        "(1.000000) can0 600#0107E39F0000C03F\n(1.010000) can0 600#0207000000000064\n",
    )
    .expect("write log");
    let out = Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .current_dir(ROOT)
        .arg("decode")
        .arg(&log)
        .args(["--dbc", "tests/fixtures/dbc/motorola_mux.dbc"])
        .output()
        .expect("imcctl runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("utf8");
    let lines: Vec<&str> = text.lines().collect();
    let r1 = cells(lines[0], lines[1]);
    assert_eq!(
        r1[1..],
        [
            ("message", "MUXED"),
            ("MUXED.MUX", "1"),
            ("MUXED.COMMON", "7"),
            ("MUXED.A1", "-2.25"),
            ("MUXED.B1", "9"),
            ("MUXED.F1", "1.5"),
            ("check", "ok"),
        ]
    );
    let r2 = cells(lines[0], lines[2]);
    assert_eq!(
        r2[2..],
        [
            ("MUXED.MUX", "2"),
            ("MUXED.COMMON", "7"),
            ("MUXED.C2", "100"),
            ("check", "ok")
        ]
    );
}

/// The sample log with a last line cut short, as when power is lost while candump writes.
fn truncated_sample(dir: &std::path::Path, tail: &[u8]) -> std::path::PathBuf {
    let mut bytes = std::fs::read(format!("{ROOT}/tests/fixtures/logs/imcd_sample.log")).unwrap();
    assert!(bytes.ends_with(b"\n"));
    bytes.extend_from_slice(tail);
    let p = dir.join("cut.log");
    std::fs::write(&p, bytes).unwrap();
    p
}

fn decode(args: &[&std::ffi::OsStr]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .current_dir(ROOT)
        .arg("decode")
        .args(args)
        .output()
        .expect("imcctl runs");
    (
        out.status.code(),
        String::from_utf8(out.stdout).expect("utf8"),
        String::from_utf8(out.stderr).expect("utf8"),
    )
}

#[test]
fn a_log_cut_mid_line_decodes_everything_before_it_with_a_warning() {
    let (_, whole, _) = decode(&["tests/fixtures/logs/imcd_sample.log".as_ref()]);
    let lines = std::fs::read_to_string(format!("{ROOT}/tests/fixtures/logs/imcd_sample.log"))
        .unwrap()
        .lines()
        .count();
    let dir = tempfile::tempdir().unwrap();
    // Cut in the timestamp, in the data, and a tail of NULs (a filesystem's unwritten block).
    // (A cut between two bytes of data leaves a valid, shorter frame: the DBC's length check
    // flags it as `dlc`, like any frame of the wrong length.)
    for tail in [
        &b"(1700000000.05"[..],
        b"(1700000000.050000) vcan0 200#4F8",
        b"\0\0\0\0\0\0\0\0",
    ] {
        let log = truncated_sample(dir.path(), tail);
        let (code, out, err) = decode(&[log.as_os_str()]);
        assert_eq!(code, Some(0), "{err}");
        assert_eq!(out, whole, "every row before the cut line, unchanged");
        let warnings: Vec<&str> = err.lines().filter(|l| l.contains("warning")).collect();
        assert_eq!(warnings.len(), 1, "{err}");
        assert!(
            warnings[0].contains(&format!("cut.log: line {}", lines + 1))
                && warnings[0].contains("cut short"),
            "{err}"
        );
        assert_eq!(
            err.lines().count(),
            3,
            "warning, summary, unknown ids: {err}"
        );

        // --strict refuses it: a one-line error naming the line, after the rows before it.
        let (code, out, err) = decode(&[log.as_os_str(), "--strict".as_ref()]);
        assert_eq!(code, Some(1), "{err}");
        assert_eq!(out, whole);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(
            err.contains(&format!("cut.log: line {}", lines + 1)),
            "{err}"
        );
    }
}

#[test]
fn plot_uses_a_log_cut_mid_line_and_strict_refuses_it() {
    let dir = tempfile::tempdir().unwrap();
    let whole = std::fs::read(format!("{ROOT}/tests/fixtures/logs/thesis-2dof.log")).unwrap();
    let n_lines = whole.iter().filter(|&&b| b == b'\n').count();
    let mut cut = whole.clone();
    cut.extend_from_slice(b"(1765800095.123456) vcan0 2");
    let log = dir.path().join("cut.log");
    std::fs::write(&log, &cut).unwrap();
    let png = dir.path().join("cut.png");
    let plot = |strict: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_imcctl"));
        c.current_dir(ROOT)
            .arg("plot")
            .arg(&log)
            .arg("-o")
            .arg(&png)
            .args(["--width", "300", "--height", "200"]);
        if strict {
            c.arg("--strict");
        }
        c.output().expect("imcctl runs")
    };
    let o = plot(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(png.is_file());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("warning") && err.contains(&format!("line {}", n_lines + 1)),
        "{err}"
    );

    std::fs::remove_file(&png).unwrap();
    let o = plot(true);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(&format!("line {}", n_lines + 1)), "{err}");
    assert!(!png.exists(), "no plot from a refused log");
}

#[test]
fn a_malformed_line_before_the_last_stays_an_error_even_when_the_last_is_cut() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(format!("{ROOT}/tests/fixtures/logs/malformed.log")).unwrap();
    bytes.extend_from_slice(b"(1700000000.0030");
    let log = dir.path().join("bad.log");
    std::fs::write(&log, bytes).unwrap();
    let (code, out, err) = decode(&[log.as_os_str()]);
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(out.lines().count(), 3, "{out}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("bad.log: line 3: bad frame `100#0`"), "{err}");
}
