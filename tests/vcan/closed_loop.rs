//! The closed loop on vcan0: imcd + imcd-plant running the linear thesis scenario
//! (scenarios/thesis.toml, eq 4.9 in the loop), recorded with `candump -l`, decoded, and
//! checked against `imc::simulate` of the same design.
//!
//! Tolerance 0.03 m/s on the speed, from the step to the end (90 s); measured 0.016 m/s max,
//! 0.0033 m/s RMS (2026-12-15, this test). Not tighter, because:
//! - the bus carries speeds in 0.01 m/s and commands in 0.01 % steps (quantisation, 0.005 m/s);
//! - imcd's ticks and the emulator's clock run unsynchronised, so a command reaches the plant
//!   0..1 period after the sample it answers; the simulation models a full period
//!   (`delay_samples = 1`), the worst case;
//! - under the VM's emulated CPU a process can wake late: tens of ms, at times over 100 ms
//!   (measured: the emulator's worst wake-up 160 ms in a debug build). So the staleness limits
//!   are raised for this run (bus.stale_periods 30, the emulator's actuator timeout 500 ms) and
//!   the release binaries are used (`scripts/test` builds them first).
//!
//! The safety envelope's rate limits are opened wide here so that they are not a difference.

use super::support::{release, Kill};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use imcd::can::Dbc;
use imcd::daemon::config::{load_from, Overrides};
use imcd::daemon::setup::prepare;
use imcd::offline::compare::compare;
use imcd::offline::log_trace::{load_log, LogNames};
use imcd::offline::summary::{summarise, Marks};
use imcd::plant::scenario::Scenario;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn env() -> Vec<(String, String)> {
    [
        ("IMCD_BUS__INTERFACE", "vcan0"),
        (
            "IMCD_BUS__DBC_PATH",
            concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc"),
        ),
        ("IMCD_LOOP__MLOCKALL", "false"),
        ("IMCD_LOOP__OVERRUN_LIMIT", "50"),
        ("IMCD_BUS__STALE_PERIODS", "30"),
        ("IMCD_SAFETY__THROTTLE_RATE_UP_PCT_S", "10000"),
        ("IMCD_SAFETY__THROTTLE_RATE_DOWN_PCT_S", "10000"),
        ("IMCD_SAFETY__BRAKE_RATE_UP_PCT_S", "10000"),
        ("IMCD_SAFETY__BRAKE_RATE_DOWN_PCT_S", "10000"),
        ("IMCD_TELEMETRY__LOG_FORMAT", "plain"),
    ]
    .iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

#[test]
fn linear_thesis_scenario_on_vcan0_matches_the_simulation() {
    let _guard = super::support::serial();
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("thesis.log");
    // The shipped thesis scenario, with the emulator's actuator timeout raised for the VM.
    let shipped = std::fs::read_to_string(format!("{ROOT}/scenarios/thesis.toml")).unwrap();
    assert!(
        !shipped.contains("[timing]"),
        "the test adds its own [timing] section"
    );
    let scenario_path = dir.path().join("thesis.toml");
    std::fs::write(
        &scenario_path,
        format!("{shipped}\n[timing]\nactuator_timeout_ms = 500.0\n"),
    )
    .unwrap();
    let scenario = scenario_path.display().to_string();
    let candump = Kill(
        Command::new("sh")
            .args(["-c", &format!("exec candump -L vcan0 > {}", log.display())])
            .spawn()
            .expect("candump"),
    );
    let imcd = Kill(
        Command::new(release("imcd"))
            .args(["--config", &format!("{ROOT}/systemd/imcd.toml")])
            .envs(env())
            .stdout(Stdio::null())
            .spawn()
            .expect("imcd"),
    );
    // The emulator starts once imcd is on the bus.
    let t0 = Instant::now();
    while !std::fs::read_to_string(&log)
        .unwrap_or_default()
        .contains(" 100#")
    {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "imcd sent nothing within 60 s"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let status = Command::new(release("imcd-plant"))
        .args([
            "--scenario",
            &scenario,
            "--interface",
            "vcan0",
            "--dbc",
            &format!("{ROOT}/dbc/imcd.dbc"),
        ])
        .status()
        .expect("imcd-plant");
    assert!(status.success(), "imcd-plant: {status}");
    // SIGTERM, then a moment for candump to write the last frames.
    // SAFETY: signalling our own child.
    unsafe { libc::kill(imcd.0.id() as i32, libc::SIGTERM) };
    std::thread::sleep(Duration::from_millis(500));
    drop(imcd);
    drop(candump);

    let dbc = Dbc::from_file(format!("{ROOT}/dbc/imcd.dbc")).unwrap();
    let (trace, facts) = load_log(&log, &dbc, &LogNames::default(), 10.0).unwrap();
    let sc = Scenario::from_file(&scenario).unwrap();
    let marks = Marks::of(&sc).unwrap();
    let s = summarise("vcan0", &trace, &facts, &marks, 0.01, sc.duration_s)
        .expect("engaged before the step");
    eprintln!("{s}");
    assert!(
        s.faults.is_empty(),
        "no faults in the thesis scenario: {:?}",
        s.faults
    );
    assert!(
        (s.step_mps - 1.0).abs() < 1e-9,
        "the scenario steps the set point by +1 m/s"
    );

    let cfg = load_from(
        &std::path::PathBuf::from(format!("{ROOT}/systemd/imcd.toml")),
        env(),
        &Overrides::default(),
    )
    .unwrap();
    let prepared = prepare(&cfg).unwrap();
    let design = prepared.design();
    // Engaged holding v0 (the emulator's rest speed), so the speed before the step is v0.
    assert!((s.set_before_mps - sc.v0_mps).abs() < 0.011);
    let c = compare(
        &trace,
        design,
        &marks,
        s.step_at_s,
        1.0,
        sc.v0_mps,
        sc.duration_s - marks.step_s - 0.5,
        1,
        (cfg.setpoint.profile == imcd::imc::setpoint::Profile::Shaped).then_some(cfg.setpoint),
    )
    .unwrap();
    eprintln!("recorded vs simulated: {c:?}");
    assert!(
        c.samples > 8000,
        "about 90 s of 100 Hz samples compared, got {}",
        c.samples
    );
    assert!(
        c.max_abs_error_mps < 0.03,
        "recorded speed off the simulation by {} m/s at {} s after the step",
        c.max_abs_error_mps,
        c.at_s
    );
}
