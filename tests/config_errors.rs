//! Bad configurations through the built `imcd --check-config`: each must exit 78 (EX_CONFIG)
//! with exactly one line on stderr naming the key, variable or line. The shipped default
//! config must pass.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn imcd(config: &Path, env: &[(&str, &str)], args: &[&str]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_imcd"));
    cmd.arg("--check-config")
        .arg("--config")
        .arg(config)
        .args(args);
    // Only the variables a case sets: an IMCD_* in the test runner's environment must not leak in.
    for (k, _) in std::env::vars() {
        if k.to_ascii_uppercase().starts_with("IMCD_") {
            cmd.env_remove(k);
        }
    }
    // --check-config loads the DBC too: use the repository's (the shipped config names the
    // installed path, /usr/share/imcd/imcd.dbc). A case may override it.
    cmd.env(
        "IMCD_BUS__DBC_PATH",
        concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc"),
    );
    cmd.envs(env.iter().copied());
    cmd.output().expect("run imcd")
}

struct Case {
    name: &'static str,
    toml: &'static str,
    env: &'static [(&'static str, &'static str)],
    args: &'static [&'static str],
    /// Every one of these must appear in the error line.
    expect: &'static [&'static str],
}

const CASES: &[Case] = &[
    Case {
        name: "unknown key",
        toml: "[loop]\nrate_hz = 100.0\nbogus = 1\n",
        env: &[],
        args: &[],
        expect: &["c.toml:3:", "loop.bogus", "unknown field `bogus`"],
    },
    Case {
        name: "unknown section",
        toml: "[bus]\ninterface = \"vcan0\"\n[telemtry]\nlog_format = \"json\"\n",
        env: &[],
        args: &[],
        expect: &["c.toml:3:", "telemtry", "unknown field"],
    },
    Case {
        name: "unknown key in a nested table",
        toml: "[bus.messages]\nwheel_speed = \"WS\"\n",
        env: &[],
        args: &[],
        expect: &["c.toml:2:", "bus.messages.wheel_speed"],
    },
    Case {
        name: "wrong type",
        toml: "[loop]\nrate_hz = \"fast\"\n",
        env: &[],
        args: &[],
        expect: &["c.toml:2:", "loop.rate_hz", "invalid type"],
    },
    Case {
        name: "integer for a boolean (no coercion)",
        toml: "[loop]\nmlockall = 1\n",
        env: &[],
        args: &[],
        expect: &["c.toml:2:", "loop.mlockall", "expected a boolean"],
    },
    Case {
        name: "rate zero",
        toml: "[loop]\nrate_hz = 0.0\n",
        env: &[],
        args: &[],
        expect: &["c.toml", "loop.rate_hz", "1..=1000 Hz"],
    },
    Case {
        name: "rate above 1 kHz",
        toml: "[loop]\nrate_hz = 1000.5\n",
        env: &[],
        args: &[],
        expect: &["loop.rate_hz", "1000.5", "1..=1000 Hz"],
    },
    Case {
        name: "lambda zero",
        toml: "[control]\nlambda = 0.0\n",
        env: &[],
        args: &[],
        expect: &["control.lambda", "above 0"],
    },
    Case {
        name: "setpoint jerk zero",
        toml: "[setpoint]\njerk_max_mps3 = 0.0\n",
        env: &[],
        args: &[],
        expect: &["setpoint.jerk_max_mps3", "above 0", "m/s^3"],
    },
    Case {
        name: "setpoint decel negative",
        toml: "[setpoint]\ndecel_max_mps2 = -3.5\n",
        env: &[],
        args: &[],
        expect: &["setpoint.decel_max_mps2", "-3.5"],
    },
    Case {
        name: "setpoint profile unknown",
        toml: "[setpoint]\nprofile = \"smooth\"\n",
        env: &[],
        args: &[],
        expect: &["setpoint.profile", "smooth"],
    },
    Case {
        name: "setpoint key without units",
        toml: "[setpoint]\naccel_max = 2.0\n",
        env: &[],
        args: &[],
        expect: &["accel_max", "unknown field"],
    },
    Case {
        name: "lambda negative",
        toml: "[control]\nlambda = -0.5\n",
        env: &[],
        args: &[],
        expect: &["control.lambda", "-0.5"],
    },
    Case {
        name: "lambda_d not a number",
        toml: "[control]\nlambda_d = nan\n",
        env: &[],
        args: &[],
        expect: &["control.lambda_d", "NaN"],
    },
    Case {
        name: "percent above 100",
        toml: "[safety]\nthrottle_max_pct = 100.1\n",
        env: &[],
        args: &[],
        expect: &["safety.throttle_max_pct", "0..=100 %"],
    },
    Case {
        name: "safe brake above the brake limit",
        toml: "[safety]\nbrake_max_pct = 30.0\nsafe_brake_pct = 40.0\n",
        env: &[],
        args: &[],
        expect: &["safety.safe_brake_pct", "brake_max_pct"],
    },
    Case {
        name: "speed limit below the lowest allowed",
        toml: "[safety]\nspeed_min_mps = -1.0\nspeed_max_mps = 0.5\n",
        env: &[],
        args: &[],
        expect: &["safety.speed_max_mps", "1..=200"],
    },
    Case {
        name: "sched_fifo priority out of range",
        toml: "[loop]\nsched_fifo_priority = 0\n",
        env: &[],
        args: &[],
        expect: &["loop.sched_fifo_priority", "1..=99"],
    },
    Case {
        name: "overrun limit never reachable",
        toml: "[loop]\noverrun_window_periods = 10\noverrun_limit = 10\n",
        env: &[],
        args: &[],
        expect: &["loop.overrun_limit"],
    },
    Case {
        name: "unknown control word",
        toml: "[control]\nmodel = \"fulll\"\n",
        env: &[],
        args: &[],
        expect: &[
            "c.toml:2:",
            "control.model",
            "unknown variant `fulll`",
            "`full`",
        ],
    },
    Case {
        name: "unknown preset",
        toml: "[control]\npreset = \"fast\"\n",
        env: &[],
        args: &[],
        expect: &["control.preset", "thesis-2dof"],
    },
    Case {
        name: "control rate differs from the loop rate",
        toml: "[loop]\nrate_hz = 100.0\n[control]\nrate_hz = 50.0\n",
        env: &[],
        args: &[],
        expect: &["control.rate_hz", "loop.rate_hz"],
    },
    Case {
        name: "bad DBC message name",
        toml: "[bus.messages]\ncruise = \"CRUISE CMD\"\n",
        env: &[],
        args: &[],
        expect: &["bus.messages.cruise", "DBC message name"],
    },
    Case {
        name: "unprotected message that imcd does not consume",
        toml: "[bus]\nunprotected_messages = [\"WHEEL_SPEEDS\", \"IMCD_STATUS\"]\n",
        env: &[],
        args: &[],
        expect: &[
            "bus.unprotected_messages",
            "IMCD_STATUS",
            "not a message imcd consumes",
        ],
    },
    Case {
        name: "unprotected message named after the configured name changed",
        toml: "[bus]\nunprotected_messages = [\"CRUISE_CMD\"]\n[bus.messages]\ncruise = \"DRIVER_CMD\"\n",
        env: &[],
        args: &[],
        expect: &["bus.unprotected_messages", "CRUISE_CMD", "DRIVER_CMD"],
    },
    Case {
        name: "TOML syntax error",
        toml: "[bus]\ninterface = \"can0\"\n[loop\nrate_hz = 100.0\n",
        env: &[],
        args: &[],
        expect: &["c.toml:3:"],
    },
    Case {
        name: "TOML value missing",
        toml: "[bus]\n\n\ninterface =\n",
        env: &[],
        args: &[],
        expect: &["c.toml:4:"],
    },
    Case {
        name: "duplicate key",
        toml: "[loop]\nrate_hz = 100.0\nrate_hz = 50.0\n",
        env: &[],
        args: &[],
        expect: &["c.toml:3:", "duplicate"],
    },
    Case {
        name: "env override of an unknown key",
        toml: "",
        env: &[("IMCD_LOOP__BOGUS", "1")],
        args: &[],
        expect: &["IMCD_LOOP__BOGUS", "loop.bogus", "unknown field"],
    },
    Case {
        name: "env override of an unknown section (single underscore)",
        toml: "",
        env: &[("IMCD_BUS_INTERFACE", "vcan0")],
        args: &[],
        expect: &["IMCD_BUS_INTERFACE", "unknown field `bus_interface`"],
    },
    Case {
        name: "env override with the wrong type",
        toml: "",
        env: &[("IMCD_LOOP__RATE_HZ", "fast")],
        args: &[],
        expect: &["IMCD_LOOP__RATE_HZ", "loop.rate_hz", "invalid type"],
    },
    Case {
        name: "env override out of range",
        toml: "[loop]\nrate_hz = 100.0\n",
        env: &[("IMCD_LOOP__RATE_HZ", "5000")],
        args: &[],
        expect: &["IMCD_LOOP__RATE_HZ", "loop.rate_hz", "1..=1000 Hz"],
    },
    Case {
        name: "env override with an unknown control word",
        toml: "",
        env: &[("IMCD_CONTROL__MODEL", "fulll")],
        args: &[],
        expect: &["IMCD_CONTROL__MODEL", "control.model", "fulll"],
    },
    Case {
        name: "env override below a value",
        toml: "",
        env: &[("IMCD_BUS__INTERFACE__NAME", "vcan0")],
        args: &[],
        expect: &["IMCD_BUS__INTERFACE__NAME"],
    },
    Case {
        name: "bad --interface",
        toml: "",
        env: &[],
        args: &["--interface", "can0/evil"],
        expect: &["--interface", "bus.interface"],
    },
    Case {
        name: "interface name too long",
        toml: "[bus]\ninterface = \"a-very-long-interface\"\n",
        env: &[],
        args: &[],
        expect: &["bus.interface", "15 bytes"],
    },
];

fn check_one_line_78(out: &Output, name: &str, expect: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(78),
        "{name}: status; stderr: {stderr}"
    );
    assert_eq!(
        stderr.lines().count(),
        1,
        "{name}: one line on stderr: {stderr:?}"
    );
    assert!(out.stdout.is_empty(), "{name}: nothing on stdout");
    for e in expect {
        assert!(stderr.contains(e), "{name}: {e:?} not in {stderr:?}");
    }
}

#[test]
fn every_bad_config_exits_78_with_one_line_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.toml");
    for case in CASES {
        std::fs::write(&path, case.toml).unwrap();
        let out = imcd(&path, case.env, case.args);
        check_one_line_78(&out, case.name, case.expect);
    }
}

#[test]
fn unreadable_files_exit_78_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.toml");
    let out = imcd(&missing, &[], &[]);
    check_one_line_78(&out, "missing file", &["missing.toml", "No such file"]);
    // A directory cannot be read as a file, even by root (file permissions would not stop it).
    let out = imcd(dir.path(), &[], &[]);
    check_one_line_78(&out, "a directory", &["cannot read config"]);
    let binary = dir.path().join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x41]).unwrap();
    let out = imcd(&binary, &[], &[]);
    check_one_line_78(&out, "not UTF-8", &["binary.toml"]);
}

fn shipped_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("systemd/imcd.toml")
}

#[test]
fn the_shipped_default_config_passes_and_prints_a_loadable_config() {
    let out = imcd(&shipped_config(), &[], &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {stderr}");
    let printed = String::from_utf8(out.stdout).unwrap();
    assert!(printed.contains("[loop]\nrate_hz = 100.0\n"), "{printed}");
    // The printed effective config is itself a valid config that prints the same.
    let dir = tempfile::tempdir().unwrap();
    let again = dir.path().join("effective.toml");
    std::fs::write(&again, &printed).unwrap();
    let out = imcd(&again, &[], &[]);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(String::from_utf8(out.stdout).unwrap(), printed);
}

#[test]
fn overrides_show_in_the_effective_config() {
    let out = imcd(
        &shipped_config(),
        &[
            ("IMCD_BUS__INTERFACE", "vcan0"),
            ("imcd_loop__rate_hz", "200"),
            // Two 100 ms CRUISE_CMD cycles at 200 Hz (the default 30 periods is 150 ms).
            ("IMCD_BUS__CRUISE_STALE_PERIODS", "40"),
        ],
        &["--allow-unstable"],
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed = String::from_utf8(out.stdout).unwrap();
    assert!(printed.contains("interface = \"vcan0\""), "{printed}");
    assert!(printed.contains("[loop]\nrate_hz = 200.0\n"), "{printed}");
    assert!(printed.contains("allow_unstable = true"), "{printed}");
    // The command line beats the environment.
    let out = imcd(
        &shipped_config(),
        &[("IMCD_BUS__INTERFACE", "vcan0")],
        &["--interface", "can1"],
    );
    assert!(String::from_utf8(out.stdout)
        .unwrap()
        .contains("interface = \"can1\""));
}

#[test]
fn bad_command_lines_exit_64_and_help_exits_0() {
    let out = Command::new(env!("CARGO_BIN_EXE_imcd"))
        .arg("--no-such-flag")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(64));
    let out = Command::new(env!("CARGO_BIN_EXE_imcd"))
        .arg("--help")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains("--check-config"));
}

#[test]
fn a_waiver_for_a_consumed_message_loads_and_is_shown() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.toml");
    std::fs::write(&path, "[bus]\nunprotected_messages = [\"CRUISE_CMD\"]\n").unwrap();
    let out = imcd(&path, &[], &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {stderr}");
    let printed = String::from_utf8(out.stdout).unwrap();
    assert!(
        printed.contains("unprotected_messages = [\"CRUISE_CMD\"]"),
        "{printed}"
    );
    assert!(
        printed.contains("# WARNING: bus.unprotected_messages: CRUISE_CMD"),
        "{printed}"
    );
}
