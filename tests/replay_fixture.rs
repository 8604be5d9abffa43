//! `imcctl replay` on a log recorded by `scripts/demo` (the thesis scenario, 2-DOF, on vcan0 in
//! the VM, 2026-12-15) with the configuration it ran with (`thesis-2dof.toml`, written by
//! `imcd --check-config` with the demo's overrides): the daemon's control loop, fed the logged
//! sensor and cruise frames on the log's clock, reproduces every recorded command exactly, and
//! replaying twice gives the same bytes.
//!
//! Exact is what this recording gives; in general candump and imcd read the bus through
//! different sockets, so a frame logged just before a command may have reached imcd just after
//! its tick, and `imcctl replay --tolerance` exists for such logs. A change to the controller
//! or the envelope that changes the commands fails this test: re-record the fixture with
//! `scripts/demo` then, and say why in the commit.

use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const FIXTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/logs/thesis-2dof.log"
);
const CONFIG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/fixtures/logs/thesis-2dof.toml"
);

fn replay(out: &std::path::Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .current_dir(ROOT)
        .args([
            "replay",
            FIXTURE,
            "--config",
            CONFIG,
            "--json",
            "--tolerance",
            "0",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .expect("imcctl runs");
    assert!(
        o.status.success(),
        "replay diverged or failed: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("json report")
}

#[test]
fn replaying_the_demo_log_reproduces_its_commands_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.log"), dir.path().join("b.log"));
    let rep = replay(&a);
    let recorded = std::fs::read_to_string(FIXTURE)
        .unwrap()
        .lines()
        .filter(|l| l.contains(" 100#"))
        .count() as u64;
    assert!(recorded > 9000, "the fixture holds a whole 95 s run");
    // Every recorded command is a tick, but the last: imcd's shutdown frame (the safe
    // command after SIGTERM).
    assert_eq!(rep["ended_with_safe_command"].as_bool(), Some(true));
    assert_eq!(
        rep["compared"].as_u64(),
        Some(recorded - 1),
        "every recorded command compared"
    );
    for d in rep["diffs"].as_array().unwrap() {
        let (name, e) = (
            d["signal"].as_str().unwrap(),
            d["max_abs_error"].as_f64().unwrap(),
        );
        assert_eq!(e, 0.0, "{name} differs by {e}");
    }
    assert_eq!(rep["diverged_ticks"].as_u64(), Some(0));
    replay(&b);
    assert_eq!(
        std::fs::read(&a).unwrap(),
        std::fs::read(&b).unwrap(),
        "replay is deterministic"
    );
    // The replayed log is a candump log of the same commands: as many ACTUATOR_CMD frames.
    let out = std::fs::read_to_string(&a).unwrap();
    assert_eq!(
        out.lines().filter(|l| l.contains(" 100#")).count() as u64,
        recorded
    );
}

/// The fixture with a last line cut short (power lost while logging): replayed up to it, with a
/// one-line warning, and every command before it still matches; `--strict` refuses it.
#[test]
fn a_log_cut_mid_line_replays_up_to_the_cut() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(FIXTURE).unwrap();
    let lines = bytes.iter().filter(|&&b| b == b'\n').count();
    bytes.extend_from_slice(b"(1765800100.000000) vca");
    let log = dir.path().join("cut.log");
    std::fs::write(&log, bytes).unwrap();
    let run = |strict: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_imcctl"));
        c.current_dir(ROOT).arg("replay").arg(&log).args([
            "--config",
            CONFIG,
            "--json",
            "--tolerance",
            "0",
        ]);
        if strict {
            c.arg("--strict");
        }
        c.output().expect("imcctl runs")
    };
    let o = run(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("warning") && err.contains(&format!("cut.log: line {}", lines + 1)),
        "{err}"
    );
    let rep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rep["diverged_ticks"].as_u64(), Some(0));
    assert!(rep["compared"].as_u64().unwrap() > 9000, "{rep}");
    assert!(rep["truncated"].as_str().unwrap().contains("cut short"));

    let o = run(true);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(&format!("line {}", lines + 1)), "{err}");
}
