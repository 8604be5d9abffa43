//! The DBC checked against the configuration at start-up, through the built `imcd`: both
//! `imcd --check-config` and a normal start must refuse a DBC the loop cannot run with (exit
//! 78, one line naming the key and the message or signal), before anything is sent. The
//! normal start is refused before the bus is opened, so these tests need no CAN interface.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn shipped_dbc() -> String {
    std::fs::read_to_string(format!("{ROOT}/dbc/imcd.dbc")).expect("dbc/imcd.dbc")
}

/// The shipped DBC with `from` replaced by `to` (which must occur exactly once).
fn edited(edits: &[(&str, &str)]) -> String {
    let mut text = shipped_dbc();
    for (from, to) in edits {
        assert_eq!(text.matches(from).count(), 1, "{from:?} in dbc/imcd.dbc");
        text = text.replace(from, to);
    }
    text
}

/// Runs `imcd` on the shipped config with `dbc` as its DBC and only the given `IMCD_*`
/// variables; `check` adds `--check-config`.
fn imcd(dir: &Path, dbc: &str, env: &[(&str, &str)], check: bool) -> Output {
    let dbc_path: PathBuf = dir.join("test.dbc");
    std::fs::write(&dbc_path, dbc).unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_imcd"));
    if check {
        cmd.arg("--check-config");
    }
    cmd.arg("--config").arg(format!("{ROOT}/systemd/imcd.toml"));
    for (k, _) in std::env::vars() {
        if k.to_ascii_uppercase().starts_with("IMCD_") {
            cmd.env_remove(k);
        }
    }
    cmd.env("IMCD_BUS__DBC_PATH", &dbc_path)
        // A normal start that got past the checks would open this interface: make sure none
        // exists, so a missing refusal shows as a bus error (69), never as a running daemon.
        .env("IMCD_BUS__INTERFACE", "imcdtest0")
        .env("IMCD_LOOP__MLOCKALL", "false")
        .env("IMCD_TELEMETRY__LOG_FORMAT", "plain")
        .envs(env.iter().copied());
    cmd.output().expect("run imcd")
}

/// Both modes exit 78 with one line on stderr containing every `expect`.
fn refused(name: &str, dbc: &str, env: &[(&str, &str)], expect: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    for check in [true, false] {
        let mode = if check { "--check-config" } else { "start" };
        let out = imcd(dir.path(), dbc, env, check);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(78),
            "{name} ({mode}): status; stderr: {stderr}"
        );
        assert_eq!(
            stderr.lines().count(),
            1,
            "{name} ({mode}): one line: {stderr:?}"
        );
        assert!(out.stdout.is_empty(), "{name} ({mode}): nothing on stdout");
        for e in expect {
            assert!(
                stderr.contains(e),
                "{name} ({mode}): {e:?} not in {stderr:?}"
            );
        }
    }
}

/// `--check-config` accepts; returns stderr.
fn accepted(name: &str, dbc: &str, env: &[(&str, &str)]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let out = imcd(dir.path(), dbc, env, true);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(0), "{name}: stderr: {stderr}");
    stderr
}

#[test]
fn a_dbc_range_narrower_than_a_configured_limit_is_refused() {
    // The shipped config has safety.throttle_max_pct = 60 and brake_max_pct = 50.
    let narrow = edited(&[(
        "SG_ THROTTLE_PCT : 16|16@1+ (0.01,0) [0|100]",
        "SG_ THROTTLE_PCT : 16|16@1+ (0.01,0) [0|10]",
    )]);
    refused(
        "THROTTLE_PCT [0|10]",
        &narrow,
        &[],
        &[
            "safety.throttle_max_pct",
            "60",
            "ACTUATOR_CMD",
            "THROTTLE_PCT",
        ],
    );
    // Raising the limit by environment is named by its variable's key all the same.
    refused(
        "THROTTLE_PCT [0|10], limit from the environment",
        &narrow,
        &[("IMCD_SAFETY__THROTTLE_MAX_PCT", "10.5")],
        &["safety.throttle_max_pct", "10.5", "THROTTLE_PCT"],
    );
    accepted(
        "THROTTLE_PCT [0|10] with throttle_max_pct = 10",
        &narrow,
        &[("IMCD_SAFETY__THROTTLE_MAX_PCT", "10")],
    );
    let brake = edited(&[(
        "SG_ BRAKE_PCT : 32|16@1+ (0.01,0) [0|100]",
        "SG_ BRAKE_PCT : 32|16@1+ (0.01,0) [0|40]",
    )]);
    refused(
        "BRAKE_PCT [0|40]",
        &brake,
        &[],
        &["safety.brake_max_pct", "50", "BRAKE_PCT"],
    );
    // A range that excludes zero cannot carry the safe command's throttle.
    let no_zero = edited(&[(
        "SG_ THROTTLE_PCT : 16|16@1+ (0.01,0) [0|100]",
        "SG_ THROTTLE_PCT : 16|16@1+ (0.01,0) [5|100]",
    )]);
    refused(
        "THROTTLE_PCT [5|100]",
        &no_zero,
        &[],
        &["THROTTLE_PCT", "0"],
    );
}

#[test]
fn a_dbc_that_cannot_carry_every_supervisor_state_fault_bit_or_structure_is_refused() {
    let state = edited(&[(
        "SG_ STATE : 12|2@1+ (1,0) [0|3]",
        "SG_ STATE : 12|2@1+ (1,0) [0|2]",
    )]);
    refused(
        "STATE [0|2]",
        &state,
        &[],
        &["bus.messages.status", "IMCD_STATUS", "STATE", "3"],
    );
    // 4095 held every bit before STRUCTURE_REFUSED (bit 12): a DBC from then must be refused.
    let bits = edited(&[(
        "SG_ FAULT_BITS : 16|16@1+ (1,0) [0|8191]",
        "SG_ FAULT_BITS : 16|16@1+ (1,0) [0|4095]",
    )]);
    refused(
        "FAULT_BITS [0|4095]",
        &bits,
        &[],
        &["IMCD_STATUS", "FAULT_BITS", "8191"],
    );
    let structure = edited(&[(
        "SG_ ACTIVE_STRUCTURE : 14|2@1+ (1,0) [0|2]",
        "SG_ ACTIVE_STRUCTURE : 14|2@1+ (1,0) [0|1]",
    )]);
    refused(
        "ACTIVE_STRUCTURE [0|1]",
        &structure,
        &[],
        &["bus.messages.status", "ACTIVE_STRUCTURE", "2"],
    );
    let active = edited(&[(
        "SG_ ACTIVE : 12|1@1+ (1,0) [0|1]",
        "SG_ ACTIVE : 12|1@1+ (2,0) [0|2]",
    )]);
    refused(
        "ACTIVE scaled by 2",
        &active,
        &[],
        &["bus.messages.actuator", "ACTIVE", "1"],
    );
}

#[test]
fn a_range_the_raw_field_cannot_hold_is_refused_by_the_loader() {
    // SPEED_ERROR is 10 bits signed at 0.02 m/s: +-10.24 m/s at most.
    let wide = edited(&[(
        "SG_ SPEED_ERROR : 40|10@1- (0.02,0) [-10.24|10.22]",
        "SG_ SPEED_ERROR : 40|10@1- (0.02,0) [-100|100]",
    )]);
    let dir = tempfile::tempdir().unwrap();
    for check in [true, false] {
        let out = imcd(dir.path(), &wide, &[], check);
        let stderr = String::from_utf8_lossy(&out.stderr);
        // A DBC that was read and refused is a configuration error (78), not an unavailable
        // file (69): systemd's RestartPreventExitStatus=78 must stop a restart loop on it.
        assert_eq!(out.status.code(), Some(78), "stderr: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr:?}");
        for e in ["IMCD_STATUS", "SPEED_ERROR", "[-100, 100]", "10-bit"] {
            assert!(stderr.contains(e), "{e:?} not in {stderr:?}");
        }
    }
}

#[test]
fn a_dbc_that_cannot_be_read_is_unavailable_69() {
    let dir = tempfile::tempdir().unwrap();
    for check in [true, false] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_imcd"));
        if check {
            cmd.arg("--check-config");
        }
        let out = cmd
            .arg("--config")
            .arg(format!("{ROOT}/systemd/imcd.toml"))
            .env("IMCD_BUS__DBC_PATH", dir.path().join("missing.dbc"))
            .env("IMCD_BUS__INTERFACE", "imcdtest0")
            .env("IMCD_LOOP__MLOCKALL", "false")
            .output()
            .expect("run imcd");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(69), "check={check}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr:?}");
        assert!(stderr.contains("missing.dbc"), "{stderr:?}");
    }
}

const NO_WHEEL_COUNTER: &[(&str, &str)] = &[
    (
        "BO_ 512 WHEEL_SPEEDS: 8 PLANT\n SG_ CRC : 0|8@1+ (1,0) [0|255] \"\" IMCD\n SG_ COUNTER : 8|4@1+ (1,0) [0|15] \"\" IMCD\n",
        "BO_ 512 WHEEL_SPEEDS: 8 PLANT\n SG_ CRC : 0|8@1+ (1,0) [0|255] \"\" IMCD\n",
    ),
    ("BA_ \"SignalRole\" SG_ 512 COUNTER 1;\n", ""),
];

const NO_DYNAMICS_CRC: &[(&str, &str)] = &[
    (
        "BO_ 528 VEHICLE_DYNAMICS: 8 PLANT\n SG_ CRC : 0|8@1+ (1,0) [0|255] \"\" IMCD\n",
        "BO_ 528 VEHICLE_DYNAMICS: 8 PLANT\n",
    ),
    ("BA_ \"SignalRole\" SG_ 528 CRC 2;\n", ""),
];

#[test]
fn a_consumed_message_without_counter_or_crc_is_refused_unless_waived() {
    let no_counter = edited(NO_WHEEL_COUNTER);
    refused(
        "WHEEL_SPEEDS without COUNTER",
        &no_counter,
        &[],
        &["WHEEL_SPEEDS", "alive counter", "bus.unprotected_messages"],
    );
    let no_crc = edited(NO_DYNAMICS_CRC);
    refused(
        "VEHICLE_DYNAMICS without CRC",
        &no_crc,
        &[],
        &["VEHICLE_DYNAMICS", "CRC", "bus.unprotected_messages"],
    );
    // Waiving another message does not waive this one.
    refused(
        "VEHICLE_DYNAMICS without CRC, WHEEL_SPEEDS waived",
        &no_crc,
        &[("IMCD_BUS__UNPROTECTED_MESSAGES", "[\"WHEEL_SPEEDS\"]")],
        &["VEHICLE_DYNAMICS", "bus.unprotected_messages"],
    );
    accepted(
        "WHEEL_SPEEDS without COUNTER, waived",
        &no_counter,
        &[("IMCD_BUS__UNPROTECTED_MESSAGES", "[\"WHEEL_SPEEDS\"]")],
    );
    accepted(
        "VEHICLE_DYNAMICS without CRC, waived",
        &no_crc,
        &[(
            "IMCD_BUS__UNPROTECTED_MESSAGES",
            "[\"WHEEL_SPEEDS\", \"VEHICLE_DYNAMICS\"]",
        )],
    );
}

#[test]
fn a_stale_timeout_under_two_message_cycles_is_refused() {
    let dbc = shipped_dbc();
    refused(
        "stale_periods = 1",
        &dbc,
        &[("IMCD_BUS__STALE_PERIODS", "1")],
        &["bus.stale_periods = 1", "WHEEL_SPEEDS", "minimum is 2"],
    );
    // 500 Hz with the default 5 periods is 10 ms: one 10 ms cycle.
    refused(
        "rate_hz = 500, stale_periods = 5",
        &dbc,
        &[
            ("IMCD_LOOP__RATE_HZ", "500"),
            ("IMCD_BUS__STALE_PERIODS", "5"),
        ],
        &["bus.stale_periods = 5", "minimum is 10"],
    );
    // CRUISE_CMD is 100 ms: 15 periods at 100 Hz is 150 ms.
    refused(
        "cruise_stale_periods = 15",
        &dbc,
        &[("IMCD_BUS__CRUISE_STALE_PERIODS", "15")],
        &[
            "bus.cruise_stale_periods = 15",
            "CRUISE_CMD",
            "minimum is 20",
        ],
    );
    accepted(
        "two cycles exactly",
        &dbc,
        &[
            ("IMCD_BUS__STALE_PERIODS", "2"),
            ("IMCD_BUS__CRUISE_STALE_PERIODS", "20"),
        ],
    );
}

/// Every configuration the repository ships or runs with builds a loop with the shipped DBC.
#[test]
fn the_repositorys_configs_pass_the_start_up_checks() {
    let dbc = shipped_dbc();
    let dir = tempfile::tempdir().unwrap();
    let stale30 = [("IMCD_BUS__STALE_PERIODS", "30")];
    for (config, env) in [
        ("systemd/imcd.toml", &[][..]),
        // scripts/demo-bus, scripts/hil-replay and tests/vcan run the shipped config so.
        ("systemd/imcd.toml", &stale30[..]),
        ("tests/fixtures/daemon/rig.toml", &[][..]),
        ("tests/fixtures/daemon/tracking.toml", &[][..]),
        ("tests/fixtures/logs/thesis-2dof.toml", &[][..]),
    ] {
        let dbc_path = dir.path().join("imcd.dbc");
        std::fs::write(&dbc_path, &dbc).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_imcd"));
        cmd.arg("--check-config")
            .arg("--config")
            .arg(format!("{ROOT}/{config}"));
        for (k, _) in std::env::vars() {
            if k.to_ascii_uppercase().starts_with("IMCD_") {
                cmd.env_remove(k);
            }
        }
        let out = cmd
            .env("IMCD_BUS__DBC_PATH", &dbc_path)
            .envs(env.iter().copied())
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{config} {env:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
